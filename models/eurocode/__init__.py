"""EN 1991-2 and the paper's impact factor: eq. (31) (``impact``), the code's dynamic factors
(``code_factors``) and the high-speed load model HSLM (``hslm``).
"""
