//! What the plant applies of a command a controller of one's own sent
//! (`CommandSample`): a NaN or infinite output is a fault named by its
//! field, and turns into the rig's safe state with its numbering kept; a
//! command asking for the safe state is no fault, whatever its outputs.

use maglev::rigs::ball::BallCommand;
use maglev::rigs::bearing::BearingCommand;
use maglev::rigs::pushpull::PushPullCommand;
use maglev::rigs::suspension::SuspensionCommand;
use maglev::rigs::CommandSample;

#[test]
fn a_nan_or_infinite_output_is_a_fault_named_by_its_field() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let s = SuspensionCommand {
            seq: 7,
            voltage_v: bad,
            ..Default::default()
        };
        assert_eq!(s.fault(), Some("voltage_v"));
        let b = BallCommand {
            voltage_v: bad,
            ..Default::default()
        };
        assert_eq!(b.fault(), Some("voltage_v"));
        let p = PushPullCommand {
            current_p_a: 0.3,
            current_n_a: bad,
            ..Default::default()
        };
        assert_eq!(p.fault(), Some("current_n_a"));
        let mut v = [1.0; 4];
        v[2] = bad;
        let r = BearingCommand {
            voltages_v: v,
            ..Default::default()
        };
        assert_eq!(r.fault(), Some("voltages_v"));
    }
}

#[test]
fn a_faulty_command_is_applied_as_the_safe_state_with_its_numbering() {
    let s = SuspensionCommand {
        seq: 42,
        t_sim_ns: 8_400_000,
        voltage_v: f64::NAN,
        reference_m: 6e-3,
        ..Default::default()
    };
    let applied = s.checked();
    assert_eq!((applied.seq, applied.t_sim_ns), (42, 8_400_000));
    assert_eq!((applied.voltage_v, applied.safe), (0.0, 1));
    assert_eq!(applied.fault(), None);
    let p = PushPullCommand {
        seq: 3,
        current_p_a: f64::INFINITY,
        current_n_a: 0.3,
        ..Default::default()
    }
    .checked();
    assert_eq!(
        (p.seq, p.current_p_a, p.current_n_a, p.safe),
        (3, 0.0, 0.0, 1)
    );
    let r = BearingCommand {
        seq: 9,
        voltages_v: [1.0, f64::NAN, 2.0, 3.0],
        ..Default::default()
    }
    .checked();
    assert_eq!((r.seq, r.voltages_v), (9, [0.0; 4]));
}

#[test]
fn good_commands_and_requests_for_the_safe_state_pass_unchanged() {
    let good = SuspensionCommand {
        seq: 1,
        voltage_v: 1e6,
        ..Default::default()
    };
    assert_eq!(good.fault(), None);
    assert_eq!(good.checked(), good);
    // The controller's own safe state carries a NaN reference and
    // whatever voltage: it asks for what the check would give.
    let safe = SuspensionCommand {
        seq: 2,
        voltage_v: f64::NAN,
        reference_m: f64::NAN,
        safe: 1,
        ..Default::default()
    };
    assert_eq!(safe.fault(), None);
    let ball = BallCommand {
        voltage_v: f64::NAN,
        safe: 1,
        ..Default::default()
    };
    assert_eq!(ball.fault(), None);
}
