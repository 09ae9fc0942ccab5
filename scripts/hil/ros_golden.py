#!/usr/bin/env python3
"""Independent reference for hil's wire formats: RIHS01 type hashes and CDR bytes of every
message, from the `rosbags` package's ROS 2 Jazzy type store (its own CDR serializer and type
hashing, not ctwin's code). Prints Rust constants; `hil/src/msgs/golden.rs` holds its output.

    pip install rosbags==0.11.9 && python3 scripts/hil/ros_golden.py
"""
import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

store = get_typestore(Stores.ROS2_JAZZY)
crtk = open(__file__.rsplit('/', 3)[0] + '/hil/msg/OperatingState.msg').read()
region = open(__file__.rsplit('/', 3)[0] + '/hil/msg/RegionRequest.msg').read()
string_stamped = open(__file__.rsplit('/', 3)[0] + '/hil/msg/StringStamped.msg').read()
store.register(get_types_from_msg(crtk, 'crtk_msgs/msg/OperatingState'))
store.register(get_types_from_msg(region, 'ctwin_msgs/msg/RegionRequest'))
store.register(get_types_from_msg(string_stamped, 'crtk_msgs/msg/StringStamped'))
T = store.types

TYPES = ['sensor_msgs/msg/JointState', 'geometry_msgs/msg/PoseStamped', 'sensor_msgs/msg/Image',
         'sensor_msgs/msg/CameraInfo', 'sensor_msgs/msg/RegionOfInterest',
         'crtk_msgs/msg/OperatingState', 'ctwin_msgs/msg/RegionRequest', 'std_msgs/msg/String',
         'sensor_msgs/msg/CompressedImage', 'crtk_msgs/msg/StringStamped',
         'geometry_msgs/msg/PoseWithCovarianceStamped']
for t in TYPES:
    print(f'// {t}: {store.hash_rihs01(t)}')

def header(sec, nsec, frame):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=frame)

roi = lambda x, y, h, w, r: T['sensor_msgs/msg/RegionOfInterest'](x_offset=x, y_offset=y, height=h, width=w, do_rectify=r)

samples = {
    'JOINT_STATE': T['sensor_msgs/msg/JointState'](
        header=header(12, 500000000, 'tc'), name=['phi', 'd'],
        position=np.array([0.25, -0.0125]), velocity=np.array([1.5]), effort=np.array([], dtype=np.float64)),
    'POSE_STAMPED': T['geometry_msgs/msg/PoseStamped'](
        header=header(1, 2, 'tc'),
        pose=T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=0.001, y=-0.002, z=0.06),
                                          orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.6, w=0.8))),
    'IMAGE': T['sensor_msgs/msg/Image'](header=header(0, 16666667, 'll'), height=2, width=3, encoding='mono8',
                                        is_bigendian=0, step=3, data=np.array([1, 2, 3, 4, 5, 6], dtype=np.uint8)),
    'CAMERA_INFO': T['sensor_msgs/msg/CameraInfo'](
        header=header(3, 4, 'll'), height=480, width=640, distortion_model='plumb_bob',
        d=np.array([-0.1, 0.01, 0.0, 0.0, 0.0]),
        k=np.array([500.0, 0, 320, 0, 500, 240, 0, 0, 1]), r=np.array([1.0, 0, 0, 0, 1, 0, 0, 0, 1]),
        p=np.array([500.0, 0, 320, -2.5, 0, 500, 240, 0, 0, 0, 1, 0]), binning_x=0, binning_y=0,
        roi=roi(10, 20, 30, 40, False)),
    'OPERATING_STATE': T['crtk_msgs/msg/OperatingState'](header=header(5, 6, ''), state='PAUSED', is_homed=True, is_busy=False),
    'COMPRESSED_IMAGE': T['sensor_msgs/msg/CompressedImage'](header=header(9, 10, 'll'), format='jpeg',
                                                              data=np.array([255, 216, 255, 217], dtype=np.uint8)),
    'STRING_STAMPED': T['crtk_msgs/msg/StringStamped'](header=header(11, 12, ''), string='enable'),
    'POSE_WITH_COVARIANCE_STAMPED': T['geometry_msgs/msg/PoseWithCovarianceStamped'](
        header=header(13, 14, 'll'),
        pose=T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=0.01, y=0.02, z=0.09),
                                             orientation=T['geometry_msgs/msg/Quaternion'](x=0.6, y=0.0, z=0.0, w=0.8)),
            covariance=np.array([float(i) * 1e-6 for i in range(36)]))),
    'REGION_REQUEST': T['ctwin_msgs/msg/RegionRequest'](header=header(7, 8, ''), first=True, left=[roi(1, 2, 3, 4, False), roi(9, 10, 11, 12, True)], right=[]),
}
for name, msg in samples.items():
    b = bytes(store.serialize_cdr(msg, msg.__msgtype__))
    print(f'pub const {name}: &[u8] = &[')
    for i in range(0, len(b), 16):
        print('    ' + ', '.join(f'0x{x:02x}' for x in b[i:i + 16]) + ',')
    print('];')
