"""Reference kernels and the MLD/MotionLCM skip transformer.

These modules are the numerical source of truth for the C++ kernels in include/bpc/nn/.
Module and parameter names are part of the weight format (docs/architecture.md): keep them in step
with the C++ side.
"""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def gelu(x):
    """Exact (erf) GELU, PyTorch's default."""
    return F.gelu(x)


def timestep_sinusoid(t, dim, flip_sin_to_cos=True, downscale_freq_shift=0.0, max_period=10000.0):
    """Sinusoidal time-step embedding as diffusers' get_timestep_embedding (MotionLCM: flip, shift 0).

    t: [B] float tensor of time steps. Returns [B, dim]: [cos, sin] when flipped, else [sin, cos].
    """
    half = dim // 2
    exponent = -math.log(max_period) * torch.arange(half, dtype=torch.float64 if t.dtype == torch.float64 else torch.float32,
                                                     device=t.device)
    exponent = exponent / (half - downscale_freq_shift)
    freqs = torch.exp(exponent)
    args = t[:, None].to(freqs.dtype) * freqs[None, :]
    emb = torch.cat([torch.sin(args), torch.cos(args)], dim=-1)
    if flip_sin_to_cos:
        emb = torch.cat([emb[:, half:], emb[:, :half]], dim=-1)
    if dim % 2 == 1:
        emb = F.pad(emb, (0, 1))
    return emb


def guidance_scale_embedding(w, dim=256):
    """LCM guidance-scale embedding (MotionLCM get_guidance_scale_embedding): w' = 1000 w,
    f_i = exp(-ln(1e4) i / (half - 1)), emb = [sin(w' f), cos(w' f)]."""
    w = w * 1000.0
    half = dim // 2
    scale = math.log(10000.0) / (half - 1)
    freqs = torch.exp(torch.arange(half, dtype=w.dtype, device=w.device) * -scale)
    args = w[:, None] * freqs[None, :]
    emb = torch.cat([torch.sin(args), torch.cos(args)], dim=1)
    if dim % 2 == 1:
        emb = F.pad(emb, (0, 1))
    return emb


class MultiheadAttention(nn.Module):
    """Multi-head scaled dot-product attention with separate q/k/v/out projections.

    Batch-first: query [B, Tq, d], key/value [B, Tk, d]. key_padding_mask [B, Tk], True = ignore.
    """

    def __init__(self, d_model, n_heads):
        super().__init__()
        assert d_model % n_heads == 0, "d_model must be divisible by n_heads"
        self.n_heads = n_heads
        self.q_proj = nn.Linear(d_model, d_model)
        self.k_proj = nn.Linear(d_model, d_model)
        self.v_proj = nn.Linear(d_model, d_model)
        self.out_proj = nn.Linear(d_model, d_model)

    def forward(self, query, key, value, key_padding_mask=None):
        b, tq, d = query.shape
        tk = key.shape[1]
        h = self.n_heads
        q = self.q_proj(query).view(b, tq, h, d // h).transpose(1, 2)
        k = self.k_proj(key).view(b, tk, h, d // h).transpose(1, 2)
        v = self.v_proj(value).view(b, tk, h, d // h).transpose(1, 2)
        scores = q @ k.transpose(-1, -2) / math.sqrt(d // h)
        if key_padding_mask is not None:
            scores = scores.masked_fill(key_padding_mask[:, None, None, :], float("-inf"))
        attn = torch.softmax(scores, dim=-1)
        out = (attn @ v).transpose(1, 2).reshape(b, tq, d)
        return self.out_proj(out)


class EncoderLayer(nn.Module):
    """Post-norm transformer encoder layer (self-attention + GELU feed-forward)."""

    def __init__(self, d_model, n_heads, ff_size, dropout=0.1):
        super().__init__()
        self.self_attn = MultiheadAttention(d_model, n_heads)
        self.norm1 = nn.LayerNorm(d_model)
        self.linear1 = nn.Linear(d_model, ff_size)
        self.linear2 = nn.Linear(ff_size, d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, memory=None, key_padding_mask=None, memory_key_padding_mask=None):
        x = self.norm1(x + self.dropout(self.self_attn(x, x, x, key_padding_mask)))
        x = self.norm2(x + self.dropout(self.linear2(self.dropout(gelu(self.linear1(x))))))
        return x


class DecoderLayer(nn.Module):
    """Post-norm transformer decoder layer (self-attention, cross-attention, GELU feed-forward)."""

    def __init__(self, d_model, n_heads, ff_size, dropout=0.1):
        super().__init__()
        self.self_attn = MultiheadAttention(d_model, n_heads)
        self.norm1 = nn.LayerNorm(d_model)
        self.cross_attn = MultiheadAttention(d_model, n_heads)
        self.norm2 = nn.LayerNorm(d_model)
        self.linear1 = nn.Linear(d_model, ff_size)
        self.linear2 = nn.Linear(ff_size, d_model)
        self.norm3 = nn.LayerNorm(d_model)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, memory=None, key_padding_mask=None, memory_key_padding_mask=None):
        x = self.norm1(x + self.dropout(self.self_attn(x, x, x, key_padding_mask)))
        x = self.norm2(x + self.dropout(self.cross_attn(x, memory, memory, memory_key_padding_mask)))
        x = self.norm3(x + self.dropout(self.linear2(self.dropout(gelu(self.linear1(x))))))
        return x


class SkipTransformer(nn.Module):
    """MLD skip transformer: (n-1)/2 input blocks, a middle block, (n-1)/2 output blocks.

    Each output block first fuses the popped input-block output: x = linear_blocks[i](cat(x, skip)).
    `residuals` (list of n tensors or None) are added to each block's output (ControlNet, eq. 8);
    for input blocks the residual is added before the skip is pushed.
    Returns the final output, and the list of block outputs when return_blocks=True.
    """

    def __init__(self, d_model, n_heads, ff_size, n_layers, decoder=False, final_norm=True, dropout=0.1):
        super().__init__()
        if n_layers % 2 != 1:
            raise ValueError("skip transformer needs an odd number of layers, got %d" % n_layers)
        n_side = (n_layers - 1) // 2
        layer = DecoderLayer if decoder else EncoderLayer
        self.input_blocks = nn.ModuleList([layer(d_model, n_heads, ff_size, dropout) for _ in range(n_side)])
        self.middle_block = layer(d_model, n_heads, ff_size, dropout)
        self.output_blocks = nn.ModuleList([layer(d_model, n_heads, ff_size, dropout) for _ in range(n_side)])
        self.linear_blocks = nn.ModuleList([nn.Linear(2 * d_model, d_model) for _ in range(n_side)])
        self.norm = nn.LayerNorm(d_model) if final_norm else None
        self.n_layers = n_layers

    def forward(self, x, memory=None, key_padding_mask=None, memory_key_padding_mask=None,
                residuals=None, return_blocks=False):
        blocks = []
        skips = []
        l = 0

        def add_residual(h, l):
            if residuals is not None and residuals[l] is not None:
                h = h + residuals[l]
            return h

        for block in self.input_blocks:
            x = add_residual(block(x, memory, key_padding_mask, memory_key_padding_mask), l)
            blocks.append(x)
            skips.append(x)
            l += 1
        x = add_residual(self.middle_block(x, memory, key_padding_mask, memory_key_padding_mask), l)
        blocks.append(x)
        l += 1
        for block, linear in zip(self.output_blocks, self.linear_blocks):
            x = linear(torch.cat([x, skips.pop()], dim=-1))
            x = add_residual(block(x, memory, key_padding_mask, memory_key_padding_mask), l)
            blocks.append(x)
            l += 1
        if self.norm is not None:
            x = self.norm(x)
        return (x, blocks) if return_blocks else x
