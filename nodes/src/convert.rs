//! Core decisions ↔ messages.

use crate::graph::SampleClock;
use pendubot_core::laws::Law;
use pendubot_core::stages::Decision;
use pendubot_core::supervisor::{Jump, Mode, Path};
use pendubot_msgs::pendubot_msgs::{self as pm, SupervisorStatus};

/// The status message of a decision at sample k; `last` is the most recent jump so far.
pub fn status(clock: &SampleClock, k: u64, d: &Decision, last: Option<&Jump>) -> SupervisorStatus {
    let e = &d.energies;
    SupervisorStatus {
        header: clock.header(k),
        sample: k,
        x_hat: d.x_hat,
        q: d.mode.q(),
        p: d.path.p(),
        tau: d.steps_in_mode as f64 * clock.ts,
        steps_in_mode: d.steps_in_mode,
        active_law: d.law.name().to_string(),
        law_entered: d.law_entered,
        w_u: e.w_u,
        w_r: e.w_r,
        w_ur: e.w_ur,
        w_ru: e.w_ru,
        last_jump_time: last.map_or(0.0, |j| j.t),
        last_jump_from: last.map_or(0, |j| j.from.q()),
        last_jump_to: last.map_or(0, |j| j.to.q()),
        last_jump_rule: last.map_or(0, |j| j.rule.number()),
        jumped: d.mode_jump.is_some() || d.path_jump.is_some(),
        angle_offsets: d.offsets,
        rezeroed: d.rezeroed,
    }
}

/// The jump message.
pub fn jump(clock: &SampleClock, k: u64, j: &Jump) -> pm::Jump {
    pm::Jump {
        header: clock.header(k),
        sample: k,
        from_q: j.from.q(),
        to_q: j.to.q(),
        from_p: j.from_path.p(),
        to_p: j.to_path.p(),
        rule: j.rule.number(),
        reason: j.rule.description().to_string(),
    }
}

/// What a controller needs of a status message.
pub fn decision(s: &SupervisorStatus, clock: &SampleClock) -> Result<Decision, String> {
    let mode = Mode::try_from(s.q).map_err(|e| e.to_string())?;
    let path = Path::try_from(s.p).map_err(|e| e.to_string())?;
    let law =
        Law::from_name(&s.active_law).ok_or_else(|| format!("unknown law {:?}", s.active_law))?;
    Ok(Decision {
        t: clock.t(s.sample),
        x_hat: s.x_hat,
        energies: pendubot_core::model::Energies {
            w_u: s.w_u,
            w_r: s.w_r,
            w_ur: s.w_ur,
            w_ru: s.w_ru,
        },
        mode,
        path,
        law,
        law_entered: s.law_entered,
        steps_in_mode: s.steps_in_mode,
        path_jump: None,
        mode_jump: None,
        offsets: s.angle_offsets,
        rezeroed: s.rezeroed,
    })
}

/// One log line for a jump, as the supervisor prints it.
pub fn jump_line(j: &Jump) -> String {
    if j.from == j.to {
        format!(
            "t={:8.4} s  p: {} -> {}  (rule {}: {})",
            j.t,
            j.from_path.p(),
            j.to_path.p(),
            j.rule.number(),
            j.rule.description()
        )
    } else {
        format!(
            "t={:8.4} s  q: {:>2} -> {:>2}  {:<13} -> {:<13} (rule {}: {})",
            j.t,
            j.from.q(),
            j.to.q(),
            j.from.name(),
            j.to.name(),
            j.rule.number(),
            j.rule.description()
        )
    }
}
