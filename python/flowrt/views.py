"""Numpy views of frames and flow masks as they lie in shared memory (no copy)."""

import numpy as np

from .contract import CONTRACT_VERSION, FlowHeader, FrameHeader, PixelFormat

_BYTES_PER_PIXEL = {PixelFormat.Rgb8: 3, PixelFormat.Label8: 1}


def _check_contract(header) -> None:
    if header.contract != CONTRACT_VERSION:
        raise ValueError(
            f"{type(header).__name__} of contract version {header.contract}, this package speaks "
            f"{CONTRACT_VERSION}: install python/flowrt from the same flowrt checkout"
        )


def frame_array(header: FrameHeader, payload: np.ndarray) -> np.ndarray:
    """The frame as `(height, width, 3)` RGB or `(height, width)` labels, viewing `payload`.

    Rows keep their stride, so the view is strided, not copied; `np.ascontiguousarray` (or
    `torch.from_numpy(...)`, which copies when needed) makes a contiguous one.
    """
    _check_contract(header)
    fmt = PixelFormat(header.format)
    bpp = _BYTES_PER_PIXEL[fmt]
    h, w, stride = header.height, header.width, header.stride_bytes
    if stride < w * bpp or payload.size < stride * h:
        raise ValueError(f"frame {header.seq}: {payload.size} bytes do not hold {h} rows of stride {stride}")
    rows = payload[: stride * h].reshape(h, stride)[:, : w * bpp]
    return rows.reshape(h, w, 3) if fmt == PixelFormat.Rgb8 else rows


def flow_array(header: FlowHeader, payload: np.ndarray) -> np.ndarray:
    """The flow as `(h_f, height, width)` uint8 masks, viewing `payload`."""
    _check_contract(header)
    shape = (header.h_f, header.height, header.width)
    n = shape[0] * shape[1] * shape[2]
    if payload.size < n:
        raise ValueError(f"flow {header.seq}: {payload.size} bytes do not hold masks of shape {shape}")
    return payload[:n].reshape(shape)

