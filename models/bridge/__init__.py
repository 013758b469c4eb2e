"""The planar bridge: element physics, the model data, assembly, the dead-load state, its
linearisation (``linear``), free vibration, responses, and the bridge prepared for stepping (the
full FE model in ``operator``, its lowest modes in ``modal_bridge``).
"""
