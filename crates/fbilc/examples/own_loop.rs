//! Your own loop from Rust (the README's library example): a transfer
//! function plant, a reference of your own, learning trial by trial with
//! the backend fbilc picks, on the window shifted by the relative degree.

use fbilc::prelude::*;

fn main() -> fbilc::Result<()> {
    let plant = ContinuousSs::from_tf(&[1.0], &[1.0, 2.0, 1.0])?.c2d_zoh(0.01)?;
    let y_d: Vec<f64> = (0..=400).map(|k| (k as f64 / 400.0).powi(2)).collect();
    let cl = ClosedLoop::new(plant, PidGains::new(2.0, 1.0, 0.1))?;
    let learner = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None)?;
    let mut u_ff = vec![0.0; 400];
    for k in 0..=10 {
        let trial = cl.simulate(&y_d, &u_ff, &Disturbances::none())?; // or your rig
        println!("trial {k:>2}: RMSE = {:.3e}", trial.rmse());
        u_ff = learner.update_trial(&u_ff, &trial.e)?; // (3.5), window-shifted by r
    }
    Ok(())
}
