//! plant-proc: the rig's physics and its amplifier, for whichever rig the
//! rig file describes. The loop is `maglev_runtime`'s.

fn main() {
    maglev_runtime::child::main(maglev_runtime::child::Role::Plant)
}
