# Real data the tests and benchmarks read from ../shared/data (beside the repository).
# The data is never copied into this repository: several sets are non-commercial.
# Each entry: folder, what it is, licence of the data, and which tests use it.
# Tests skip with a clear reason when a folder is absent (tests/conftest.py::shared_data).
datasets:
  - folder: 7scenes_redkitchen_tsdf
    what: 1000 real Kinect RGB-D frames (640x480) of the 7-Scenes redkitchen with GT poses and gravity
    licence: MSR 7-Scenes, non-commercial (data); tsdf-fusion-python BSD-2 (repo)
    used_by: [ingest (7-Scenes layout), mapping (segmentation, places), bag round trips, benchmarks]
    files: {frames: 1000, intrinsics: camera-intrinsics.txt, gravity: gravity-direction.txt}
  - folder: tum_trajectories_and_bags_evo
    what: ROS 1 .bag, ROS 2 .db3 and .mcap bags with tf / odometry / poses (no images) and TUM ground truth
    licence: TUM CC BY 4.0 (trajectories); evo GPL-3 (repo); the bags are evo test data
    used_by: [ingest pose/tf reading from bags]
  - folder: replica_office0_nvblox
    what: Replica office0 mesh, 4 RGB-D frames and the 2000-pose trajectory (NICE-SLAM layout)
    licence: Replica research licence
    used_by: [ingest (Replica layout), sim (render from a mesh and trajectory)]
  - folder: open3d_testdata
    what: ICL-NUIM living room (211 frames, synthetic) with trajectory, single TUM/NYU/SUN frames
    licence: Open3D MIT (repo); ICL-NUIM CC BY 3.0; TUM CC BY 4.0
    used_by: [ingest (ICL-NUIM / Open3D layout, TUM)]
  - folder: 3dmatch_nvblox
    what: 5 real RGB-D frames with poses in the 3DMatch/SUN3D layout
    licence: 3DMatch/SUN3D academic; nvblox Apache-2.0 (repo)
    used_by: [ingest (3DMatch layout)]
  - folder: slambook2_rgbd
    what: 5 real home frames with poses (mm depth) and one TUM frame pair
    licence: slambook2 MIT (repo); TUM CC BY 4.0
    used_by: [ingest]
  - folder: navqa
    what: NaVQA (ReMEmbR) 210 questions over 7 CODa sequences
    licence: NVIDIA non-commercial
    used_by: [eval navqa (remembr protocol)]
  - folder: oc_navqa
    what: OC-NaVQA (DAAAM) question JSONs and corrected CSV with GT object positions
    licence: BSD-3 (repo); derived from NaVQA, non-commercial
    used_by: [eval navqa (daaam protocol)]
