//! Learning on a nominal model while the actual plant differs: the learner
//! and the plant are separate arguments of `run_ilc`, so no special code.
//! Here the learner uses the printed model (5.3) and the "real" motor has a
//! 20 % larger input gain.
//!
//! Run: `cargo run --release -p fbilc --example model_mismatch`
use fbilc::prelude::*;

fn main() -> fbilc::Result<()> {
    let nominal = dc_motor::printed_5_3();
    let actual = DiscreteSs::new(
        &nominal.a_rows(),
        nominal.b().iter().map(|b| 1.2 * b).collect(),
        nominal.c().to_vec(),
        0.0,
        nominal.ts(),
    )?;
    let y_d = reference::paper_known_task().sample(nominal.ts())?;
    let gains = PidGains::paper_initial();
    let learner = DenseNoilc::new(
        LiftedSystem::from_loop(&ClosedLoop::new(nominal, gains)?, &y_d)?,
        NoilcWeights::paper(),
    )?;
    let mut rig = SimulatedPlant::new(ClosedLoop::new(actual, gains)?, y_d)?;
    let mut show =
        |s: &TrialStats, _: &TrialRecord| println!("trial {:>2}: RMSE = {:.6}", s.trial, s.rmse);
    run_ilc(&learner, &mut rig, vec![0.0; learner.n()], 20, &mut show)?;
    Ok(())
}
