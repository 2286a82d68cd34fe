"""One module per report page (or group of pages): results in, a Figure out.

Each study names its pages' drawing functions here (``"module:function"``, see
:class:`~mrac_analysis.experiments.registry.Page`), so no experiment imports matplotlib.
"""
