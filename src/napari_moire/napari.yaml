name: napari-moire
display_name: napari Moiré
visibility: public
categories: ["Image Processing", "Measurement"]
contributions:
  commands:
    - id: napari-moire.convert_widget
      title: Convert to dots
      python_name: napari_moire._qt.convert:ConvertWidget
    - id: napari-moire.superimpose_widget
      title: Superimpose (live Moiré)
      python_name: napari_moire._qt.superimpose:SuperimposeWidget
    - id: napari-moire.detect_widget
      title: Find ring centres
      python_name: napari_moire._qt.detect:DetectWidget
    - id: napari-moire.measure_widget
      title: Measure disparity / depth
      python_name: napari_moire._qt.measure:MeasureWidget
    - id: napari-moire.match_widget
      title: Match images
      python_name: napari_moire._qt.match:MatchWidget
    - id: napari-moire.pipeline_widget
      title: Moiré pipeline
      python_name: napari_moire._qt.pipeline:PipelineWidget
    - id: napari-moire.stereo_widget
      title: Disparity map (real stereo)
      python_name: napari_moire._qt.stereo:StereoWidget
    - id: napari-moire.explorer_widget
      title: Moiré explorer (drag the rotation centre)
      python_name: napari_moire._qt.explorer:ExplorerWidget
    - id: napari-moire.sample_random_dots
      title: Random-dot stereo pair
      python_name: napari_moire.samples:random_dots_layers
    - id: napari-moire.sample_two_regions
      title: Two-region random-dot stereo pair
      python_name: napari_moire.samples:two_regions_layers
    - id: napari-moire.sample_camera
      title: Camera with shifted and noisy copies
      python_name: napari_moire.samples:camera_layers
    - id: napari-moire.sample_motorcycle
      title: Middlebury Motorcycle stereo pair
      python_name: napari_moire.samples:motorcycle_layers
    - id: napari-moire.sample_faces
      title: Faces with a probe
      python_name: napari_moire._napari.samples:faces_sample
  widgets:
    - command: napari-moire.pipeline_widget
      display_name: Moiré pipeline
    - command: napari-moire.convert_widget
      display_name: Convert to dots
    - command: napari-moire.superimpose_widget
      display_name: Superimpose
    - command: napari-moire.detect_widget
      display_name: Find ring centres
    - command: napari-moire.measure_widget
      display_name: Measure disparity / depth
    - command: napari-moire.stereo_widget
      display_name: Disparity map
    - command: napari-moire.match_widget
      display_name: Match
    - command: napari-moire.explorer_widget
      display_name: Moiré explorer
  sample_data:
    - key: random_dots
      display_name: Random-dot stereo pair (d = 3 px)
      command: napari-moire.sample_random_dots
    - key: two_regions
      display_name: Two regions (top d = 4 px, bottom 0)
      command: napari-moire.sample_two_regions
    - key: camera
      display_name: Camera, shifted 2 px, and noisy
      command: napari-moire.sample_camera
    - key: motorcycle
      display_name: Middlebury Motorcycle (with ground truth)
      command: napari-moire.sample_motorcycle
    - key: faces
      display_name: Five faces and a probe
      command: napari-moire.sample_faces
  menus:
    napari/layers/filter:
      - command: napari-moire.convert_widget
      - command: napari-moire.superimpose_widget
      - command: napari-moire.explorer_widget
    napari/layers/measure:
      - command: napari-moire.pipeline_widget
      - command: napari-moire.detect_widget
      - command: napari-moire.measure_widget
      - command: napari-moire.stereo_widget
      - command: napari-moire.match_widget
