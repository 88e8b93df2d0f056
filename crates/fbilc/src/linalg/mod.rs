//! Linear algebra the lifted framework needs beyond faer: lower-triangular
//! Toeplitz operators, extreme eigenvalues by counting (Sylvester's law of
//! inertia), the dense 2-norm and the frequency response of a small state
//! space.

pub mod inertia;
pub mod norms;
pub mod response;
pub mod toeplitz;

pub use norms::dense_norm2;
pub use response::response;
pub use toeplitz::{causal_convolution, LowerToeplitz};
