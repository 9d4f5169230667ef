//! What the integration tests that run the UDP nodes share (`mod common;` in each).

use teleop_core::control::link::{MasterSide, SlaveSide};
use teleop_core::net::backend::SimJoint;
use teleop_core::net::node::{Node, NodeSettings};
use teleop_core::net::Key;
use teleop_core::sim::system::SystemSettings;

/// Node settings binding both sides to 127.0.0.1 on ports the OS picks.
pub fn loopback() -> NodeSettings {
    let local = "127.0.0.1:0".parse().unwrap();
    NodeSettings::new(local, local)
}

/// The master and the slave node of `s` with the simulated joints, under `keys`
/// (master's, slave's), each given the other's address as its peer.
pub fn connected_nodes(
    s: &SystemSettings,
    node: &NodeSettings,
    keys: (Option<Key>, Option<Key>),
) -> (Node<MasterSide, SimJoint>, Node<SlaveSide, SimJoint>) {
    let mut m = Node::<MasterSide, _>::new(s, node, keys.0, SimJoint::master(s).unwrap()).unwrap();
    let mut sl = Node::<SlaveSide, _>::new(s, node, keys.1, SimJoint::slave(s).unwrap()).unwrap();
    m.set_peer(sl.local_addr().unwrap()).unwrap();
    sl.set_peer(m.local_addr().unwrap()).unwrap();
    (m, sl)
}
