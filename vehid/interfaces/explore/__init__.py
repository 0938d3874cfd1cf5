"""``vehid explore``: a local web app to move the settings of a crossing and watch the bound,
a simulated record, a least-squares fit and the contact force follow.

:mod:`.logic` computes one state of the app from its inputs (no web stack); :mod:`.app` lays it
out as a Bokeh server document on 127.0.0.1; :mod:`.command` is the command-line hook. Nothing
here is imported by ``import vehid``; Bokeh is the optional extra ``explore``.
"""
