//! gradeflow over Zenoh: the key space, session configuration, the encodings remote users
//! read (raw tensors, ROS 2 `sensor_msgs/msg/Image`, PNG previews, JSON) and node health.
//!
//! The binaries: `gradeflow-bridge` republishes graph outputs (remote monitoring, and the
//! sending end of a multi-host link); `gradeflow-bridge-import` is the receiving end of a
//! link. `gradeflow monitor` (in the CLI) is a client of both.

pub mod encode;
pub mod keys;
pub mod session;
pub mod status;
