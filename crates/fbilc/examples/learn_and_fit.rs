//! Algorithm 1 then Algorithm 2 on the paper's DC motor (5.3), step by step,
//! driving the learner's `update` by hand as a rig's between-trials loop would.
//!
//! Run: `cargo run --release -p fbilc --example learn_and_fit`
use fbilc::prelude::*;

fn main() -> fbilc::Result<()> {
    let plant = dc_motor::printed_5_3();
    let y_d = reference::paper_known_task().sample(plant.ts())?;
    let cl = ClosedLoop::new(plant.clone(), PidGains::paper_initial())?;
    println!(
        "initial loop: largest pole |z| = {:.6}",
        cl.require_stable()?
    );

    let learner = DenseNoilc::new(LiftedSystem::from_loop(&cl, &y_d)?, NoilcWeights::paper())?;
    println!("beta (4.27) = {:.6}", learner.beta()?);

    let mut u_ff = vec![0.0; learner.n()];
    let mut last = None;
    for k in 0..=20 {
        let trial = cl.simulate(&y_d, &u_ff, &Disturbances::none())?;
        println!("trial {k:>2}: RMSE = {:.6}", trial.rmse());
        u_ff = learner.update(&u_ff, trial.lifted_error())?;
        last = Some(trial);
    }
    let last = last.expect("ran");
    let learned = fit::learned_pid_literal(&plant, &last)?;
    let g = learned.fit.gains;
    println!(
        "learned PID (3.17): Kp = {:.4}, Ki = {:.4}, Kd = {:.4}; largest pole |z| = {:.4} ({})",
        g.kp,
        g.ki,
        g.kd,
        learned.max_pole_radius,
        if learned.stable { "stable" } else { "unstable" }
    );
    Ok(())
}
