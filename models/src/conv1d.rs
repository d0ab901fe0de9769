//! Conv1d whose gradients are right: candle 0.11's CPU `conv1d` computes a wrong result when its
//! kernel is not contiguous, and its backward passes one (the kernel's gradient convolves with
//! the transposed output gradient as the kernel) as well as the `conv_transpose1d` col2im path
//! (the input's gradient whenever padding is 0), so every kernel gradient of a Conv1d, and the
//! input gradient of the 1x1 and unpadded ones, came out wrong and the UNet did not learn.
//! Here the convolution is im2col from `narrow` and `stack` and one `matmul`, whose backward
//! passes are plain. Same `weight` (out, in, k) and `bias` names and initialisation as
//! `candle_nn::conv1d`, so checkpoints and seeded weights are unchanged.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

/// `x` (B, C, L) convolved with `kernel` (O, C, k) at `padding` and `stride`: (B, O, L_out).
pub fn conv1d(x: &Tensor, kernel: &Tensor, padding: usize, stride: usize) -> Result<Tensor> {
    let (b, c, l) = x.dims3()?;
    let (o, c2, k) = kernel.dims3()?;
    if c != c2 || stride == 0 || l + 2 * padding < k {
        candle_core::bail!(
            "conv1d: input (B, {c}, {l}) does not fit kernel ({o}, {c2}, {k}) at padding {padding}, stride {stride}"
        );
    }
    let x = x.pad_with_zeros(2, padding, padding)?;
    let l_out = (l + 2 * padding - k) / stride + 1;
    // Tap j sees x[j + i·stride] for i < l_out: a narrow, subsampled by a reshape when strided.
    let span = (l_out - 1) * stride + 1;
    let taps = (0..k)
        .map(|j| {
            let tap = x.narrow(2, j, span)?;
            if stride == 1 {
                return Ok(tap);
            }
            tap.pad_with_zeros(2, 0, stride - 1)?
                .reshape((b, c, l_out, stride))?
                .narrow(3, 0, 1)?
                .squeeze(3)
        })
        .collect::<Result<Vec<_>>>()?;
    // (C, k, B, L_out) -> (C·k, B·L_out), rows in the kernel's (c, j) order: one 2-D matmul,
    // whose backward needs no sum over a broadcast batch.
    let cols = Tensor::stack(&taps, 0)?
        .permute((2, 0, 1, 3))?
        .contiguous()?
        .reshape((c * k, b * l_out))?;
    kernel
        .reshape((o, c * k))?
        .matmul(&cols)?
        .reshape((o, b, l_out))?
        .transpose(0, 1)?
        .contiguous()
}

#[derive(Debug, Clone)]
pub struct Conv1d {
    weight: Tensor,
    bias: Tensor,
    padding: usize,
    stride: usize,
}

impl Conv1d {
    /// `candle_nn::conv1d`'s variables: weight Kaiming-normal, bias uniform in ±1/√cin.
    pub fn new(
        cin: usize,
        cout: usize,
        k: usize,
        padding: usize,
        stride: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let weight = vb.get_with_hints(
            (cout, cin, k),
            "weight",
            candle_nn::init::DEFAULT_KAIMING_NORMAL,
        )?;
        let bound = 1. / (cin as f64).sqrt();
        let bias = vb.get_with_hints(
            cout,
            "bias",
            candle_nn::Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        Ok(Self {
            weight,
            bias,
            padding,
            stride,
        })
    }
}

impl Module for Conv1d {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        conv1d(x, &self.weight, self.padding, self.stride)?.broadcast_add(&self.bias.reshape((
            1,
            (),
            1,
        ))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};

    /// Largest relative difference between the gradient of `sum(f(v)·w)` with respect to `v` and
    /// its central finite difference, over a spread of elements (f64: no rounding in the way).
    fn gradient_error(v: &Tensor, f: &dyn Fn(&Tensor) -> Tensor) -> f64 {
        let var = Var::from_tensor(v).unwrap();
        let w = Tensor::randn(0f64, 1., f(v).shape(), v.device()).unwrap();
        let loss = |t: &Tensor| f(t).mul(&w).unwrap().sum_all().unwrap();
        let grads = loss(var.as_tensor()).backward().unwrap();
        let g = grads.get(var.as_tensor()).unwrap();
        let g = g.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let vals = v.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let at = |i: usize, d: f64| {
            let mut x = vals.clone();
            x[i] += d;
            let t = Tensor::from_vec(x, v.shape(), v.device()).unwrap();
            loss(&t).to_scalar::<f64>().unwrap()
        };
        (0..vals.len())
            .step_by((vals.len() / 40).max(1))
            .map(|i| {
                let fd = (at(i, 1e-4) - at(i, -1e-4)) / 2e-4;
                (fd - g[i]).abs() / (fd.abs() + 1e-3)
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn matches_candle_forward_and_its_gradients_match_finite_differences() {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f64, 1., (2, 4, 16), &dev).unwrap();
        for (k, padding, stride) in [(5, 2, 1), (5, 0, 1), (1, 0, 1), (3, 1, 2), (4, 0, 3)] {
            let kernel = Tensor::randn(0f64, 1., (6, 4, k), &dev).unwrap();
            let ours = conv1d(&x, &kernel, padding, stride).unwrap();
            // candle's forward is right for a contiguous kernel.
            let theirs = x.conv1d(&kernel, padding, stride, 1, 1).unwrap();
            assert_eq!(ours.dims(), theirs.dims(), "k {k} p {padding} s {stride}");
            let diff = crate::max_abs_diff(&ours, &theirs);
            assert!(
                diff < 1e-9,
                "k {k} p {padding} s {stride}: forward off by {diff}"
            );
            let input = gradient_error(&x, &|x| conv1d(x, &kernel, padding, stride).unwrap());
            let weight = gradient_error(&kernel, &|w| conv1d(&x, w, padding, stride).unwrap());
            assert!(
                input < 1e-5 && weight < 1e-5,
                "k {k} p {padding} s {stride}: gradient errors {input} (input), {weight} (kernel)"
            );
        }
    }

    #[test]
    fn candle_conv1d_gradients_are_still_wrong() {
        // Pins the reason this module exists: when a candle release fixes its CPU conv1d
        // backward this fails, and flowrt can go back to candle_nn::Conv1d.
        let dev = Device::Cpu;
        let x = Tensor::randn(0f64, 1., (2, 4, 16), &dev).unwrap();
        let kernel = Tensor::randn(0f64, 1., (6, 4, 3), &dev).unwrap();
        let err = gradient_error(&kernel, &|w| x.conv1d(w, 1, 1, 1, 1).unwrap());
        assert!(
            err > 0.1,
            "candle's conv1d kernel gradient is right now ({err})"
        );
    }

    #[test]
    fn loads_candle_nn_names() {
        let dev = Device::Cpu;
        let vm = candle_nn::VarMap::new();
        Conv1d::new(
            3,
            5,
            3,
            1,
            1,
            VarBuilder::from_varmap(&vm, DType::F32, &dev),
        )
        .unwrap();
        let mut names: Vec<_> = vm.data().lock().unwrap().keys().cloned().collect();
        names.sort();
        assert_eq!(names, ["bias", "weight"]);
    }
}
