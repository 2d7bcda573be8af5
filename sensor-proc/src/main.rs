//! sensor-proc: the rig's sensors, sampled at the sensor rate, for whichever rig the
//! rig file describes. The loop is `maglev_runtime`'s.

fn main() {
    maglev_runtime::role::main(maglev_runtime::role::Role::Sensor)
}
