# Conda environment for `snakemake --sdm conda`: mirrors envs/requirements.txt exactly
# (tests/test_packaging.py fails if the two disagree). libusb is the system library Open3D needs.
name: xdmap
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - libusb
  - pip:
      - gtsam==4.3.0
      - jsonschema==4.26.0
      - matplotlib==3.11.2
      - numpy==2.4.6
      - open3d==0.20.0
      - opencv-python-headless==5.1.0.95
      - pandas==3.1.2
      - pillow==13.0.0
      - pyarrow==26.0.1
      - pycocotools==2.0.11
      - pyyaml==6.0.4
      - scipy==1.17.1
      - snakemake==9.27.1
      - torch==2.13.0
      - tqdm==4.70.1
      - transformers==5.27.1
      - -e ../
