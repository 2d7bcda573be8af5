//! control-proc: the fixed-rate controller loop, for whichever rig the
//! rig file describes. The loop is `maglev_runtime`'s.

fn main() {
    maglev_runtime::role::main(maglev_runtime::role::Role::Control)
}
