"""Rail irregularities r(x): the sine and smooth kinds (``irregularity``), random profiles from
track spectra (``psd``), measured profiles (``measured``) and the registry of kinds (``registry``).
"""
