//! plant-proc: the rig's physics and its amplifier, for whichever rig the
//! rig file describes. The loop is `maglev_runtime`'s.

fn main() {
    maglev_runtime::role::main(maglev_runtime::role::Role::Plant)
}
