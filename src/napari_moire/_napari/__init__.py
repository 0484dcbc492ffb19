"""The napari side of napari-moire that needs no Qt: layers ⇄ arrays, layer builders.

``layers`` reads arrays out of layers and places output layers (``output_tuple``,
``add_outputs``); ``results`` builds the layers of each core result type;
``samples`` frames the samples laid out as grids; ``launch`` opens napari for
``napari-moire gui``. Nothing here imports Qt or magicgui (tests/_napari checks it):
the dock widgets in :mod:`napari_moire._qt` are the only Qt clients.
"""
