//! π_f as the service runs it: built from `[predictor]`, checked against `[cadence]`, fed with
//! frames straight from shared memory.

use candle_core::{Device, Tensor};
use flowrt_models::flow_predictor::{self, FlowPredictor};
use flowrt_runtime::bus::ReceivedSlice;
use flowrt_runtime::msg::FrameHeader;
use rt_config::Preset;

use flowrt_infer::model::{self, InferError, ModelError};
use flowrt_infer::preprocess::{FrameError, Preprocessor};

/// The predictor, its instruction embedding and its input buffer.
pub struct FlowModel {
    net: FlowPredictor,
    instruction: Tensor,
    cfg: flow_predictor::Config,
    device: Device,
    prep: Preprocessor,
    input: Vec<f32>,
}

impl FlowModel {
    /// Builds π_f from `[predictor]` for agent frames of `[cameras.agent]`, and runs one warm-up
    /// inference (the first forward pass allocates and is several times slower).
    pub fn configure(cfg: &rt_config::Config) -> Result<Self, ModelError> {
        let p = &cfg.predictor;
        let net_cfg = match p.model.preset {
            Preset::Tiny => flow_predictor::Config::tiny(),
            Preset::Paper => flow_predictor::Config::paper(),
        };
        model::check_horizon("cadence.h_o", cfg.cadence.h_o, p.model.preset, net_cfg.h_o)?;
        model::check_horizon("cadence.h_f", cfg.cadence.h_f, p.model.preset, net_cfg.h_f)?;
        let device = model::device("predictor", &p.model)?;
        let net = model::build("predictor", &p.model, &device, |vb| {
            FlowPredictor::new(&net_cfg, vb)
        })?;
        let instruction = model::embed_instruction(
            &p.text_encoder,
            &p.instruction,
            p.model.seed,
            net_cfg.instr_dim,
            &device,
        )?;
        if instruction.dims() != [1, net_cfg.instr_dim] {
            return Err(ModelError::InstructionWidth {
                encoder: p.text_encoder.clone(),
                preset: rt_config::Choice::name(p.model.preset),
                found: instruction.dims().last().copied().unwrap_or(0),
                expected: net_cfg.instr_dim,
            });
        }
        let agent = &cfg.cameras.agent;
        let mut model = Self {
            net,
            instruction,
            prep: Preprocessor::new("agent", (agent.width, agent.height), net_cfg.image_size),
            cfg: net_cfg,
            device,
            input: Vec::new(),
        };
        model.warm_up().map_err(|source| ModelError::WarmUp {
            service: "predictor",
            source,
        })?;
        Ok(model)
    }

    /// Whether an agent frame can be used (the contract, RGB8, the configured size).
    pub fn check_frame(&self, header: &FrameHeader, payload_len: usize) -> Result<(), FrameError> {
        self.prep.check(header, payload_len)
    }

    /// Observed frames per prediction.
    pub fn h_o(&self) -> usize {
        self.cfg.h_o
    }

    /// (h_f, height, width) of the predicted masks.
    pub fn mask_shape(&self) -> (usize, usize, usize) {
        (self.cfg.h_f, self.cfg.mask_size.0, self.cfg.mask_size.1)
    }

    /// Mask logits (h_f · height · width, row-major) from h_o frames, oldest first.
    pub fn predict(
        &mut self,
        frames: &[&ReceivedSlice<FrameHeader>],
    ) -> Result<Vec<f32>, InferError> {
        self.input.clear();
        for f in frames {
            self.prep
                .push_normalised(f.header(), f.payload(), &mut self.input)?;
        }
        self.forward()
    }

    fn forward(&self) -> Result<Vec<f32>, InferError> {
        let (h, w) = self.cfg.image_size;
        let frames = Tensor::from_slice(&self.input, (1, self.cfg.h_o, 3, h, w), &self.device)?;
        let logits = self.net.predict(&frames, &self.instruction)?;
        Ok(logits.flatten_all()?.to_vec1::<f32>()?)
    }

    /// One prediction on grey frames of the configured camera size.
    fn warm_up(&mut self) -> Result<(), InferError> {
        let (header, grey) = self.prep.grey_frame();
        self.input.clear();
        for _ in 0..self.cfg.h_o {
            self.prep.push_normalised(&header, &grey, &mut self.input)?;
        }
        self.forward().map(drop)
    }
}
