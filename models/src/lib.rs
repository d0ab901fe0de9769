//! flowrt-models: the object-flow predictor and the flow-conditioned diffusion policy in candle.
pub mod activation;
pub mod attention;
pub mod conv_transpose;
pub mod dinov2;
pub mod flow_cnn;
pub mod flow_predictor;
pub mod layer_norm;
pub mod losses;
pub mod metrics;
pub mod normalizer;
pub mod policy;
pub mod rng;
pub mod scheduler;
pub mod unet1d;
pub mod vit_block;
pub mod weights;
