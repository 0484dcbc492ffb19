"""The napari side of napari-moire that needs no Qt: layers ⇄ arrays, layer builders, stages.

``layers`` reads arrays out of layers and places output layers (``output_tuple``,
``add_outputs``); ``results`` builds the layers of each core result type;
``steps`` runs a stage's steps (``run_steps``, and ``check_cancelled`` for a
widget's Cancel); one module per stage (``convert``, ``superimpose``, ``detect``,
``measure``, ``match``, ``pipeline``, ``stereo``) holds its steps and its function
on layers (layers in → :class:`~.layers.StageOutput` out); ``samples`` frames the
samples laid out as grids; ``launch`` opens napari for ``napari-moire gui``.
Nothing here imports Qt or magicgui (tests/_napari checks it): the dock widgets in
:mod:`napari_moire._qt` are the only Qt clients, each running the steps of the
stage module of its name.
"""
