//! What travels between kata and a robot, below both the link (live) and the
//! episodes (recorded): the standard ROS 2 messages and their CDR encoding
//! ([`msg`]), the mapping between a profile's signals and message fields
//! ([`codec`]), and where each topic lives on the Zenoh network
//! ([`topics`]), and camera frames ([`image`]). Pure data, no I/O.

pub mod codec;
pub mod image;
pub mod msg;
pub mod topics;
