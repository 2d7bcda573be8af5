//! Sample types and topics of the bus's own tests: the bus is generic over
//! its payloads and names no rig.

// Each test binary uses a part of it.
#![allow(dead_code)]

use iceoryx2::prelude::ZeroCopySend;
use maglev_bus::bus::Topic;

/// A reading with the shape of a rig's measurement: a number, stamps and
/// three values.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev_bus_tests::Reading")]
#[repr(C)]
pub struct Reading {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub state_seq: u64,
    pub t_plant_publish_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub gap_m: f64,
    pub velocity_m_s: f64,
    pub current_a: f64,
}

/// An answer to a reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev_bus_tests::Order")]
#[repr(C)]
pub struct Order {
    pub seq: u64,
    pub voltage_v: f64,
}

pub const READINGS: Topic<Reading> = Topic::new("test/reading");
pub const ORDERS: Topic<Order> = Topic::new("test/order");
