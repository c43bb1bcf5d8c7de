"""Reference models of bpc: motion VAE, text encoder, latent denoiser, Phase ControlNet, phase encoder
and the body-part periodic autoencoders (phase extractors).

Every size comes from a config dict (the same dict that is exported as JSON beside the weights).
Parameter names are the weight format; the C++ side (include/bpc/model/) reads the same names.
"""
import functools
import math
import re

import torch
import torch.nn as nn
import torch.nn.functional as F

from .nn import SkipTransformer, timestep_sinusoid, guidance_scale_embedding


def _table(n, d, std=0.02):
    return nn.Parameter(torch.randn(n, d) * std)


# --------------------------------------------------------------------------------------------------
# Motion VAE (MLD-style, latent = n_latent tokens x latent_dim)
# --------------------------------------------------------------------------------------------------
def latent_tokens(n_frames, n_latent, frames_per_token=0):
    """Number of latent tokens for a clip of n_frames: n_latent (the whole clip in n_latent segments) or, with
    frames_per_token > 0 (the time-invariant layout), ceil(n_frames / frames_per_token), each token covering
    a fixed duration. The C++ twin is bpc::model::latent_tokens (include/bpc/model/model_config.hpp)."""
    if frames_per_token <= 0:
        return n_latent
    return max(1, min(n_latent, -(-n_frames // frames_per_token)))


@functools.lru_cache(maxsize=4096)
def time_alignment(n_frames, n_latent, frames_per_token=0):
    """Linear interpolation matrix [n_frames, n_latent] from n_latent latent tokens to frames.

    Token i sits at frame (i + 0.5) * s - 0.5 with s = n_frames / n_latent (the centres of n_latent equal
    segments; align_corners=False) or s = frames_per_token when that is > 0 (fixed-duration tokens); frames
    beyond the first/last centre take that token. Rows sum to 1. The C++ twin is bpc::model::time_alignment
    (include/bpc/model/vae.hpp)."""
    s = float(frames_per_token) if frames_per_token > 0 else n_frames / n_latent
    w = torch.zeros(n_frames, n_latent, dtype=torch.float64)
    for t in range(n_frames):
        u = min(max((t + 0.5) / s - 0.5, 0.0), n_latent - 1.0)
        i0 = int(math.floor(u))
        i1 = min(i0 + 1, n_latent - 1)
        f = u - i0
        w[t, i0] += 1.0 - f
        w[t, i1] += f
    return w


@functools.lru_cache(maxsize=4096)
def time_pooling(n_frames, n_latent, frames_per_token=0):
    """[n_latent, n_frames]: the transpose of time_alignment with rows normalised to sum 1 (a triangular
    window average of the frames around each token's centre)."""
    p = time_alignment(n_frames, n_latent, frames_per_token).t()
    return p / p.sum(1, keepdim=True).clamp(min=1e-12)


def token_mask(lengths, n_tokens, n_latent, frames_per_token):
    """[B, n_tokens] True = a valid latent token of clip j (lengths [B] frames)."""
    counts = torch.tensor([latent_tokens(int(v), n_latent, frames_per_token) for v in lengths])
    return torch.arange(n_tokens)[None] < counts[:, None]


class MotionVAE(nn.Module):
    """cfg keys: nfeats, d_model, n_heads, ff_size, n_layers, n_latent, latent_dim, max_frames, and optional
    time_aligned (default False) and frames_per_token (default 0; needs time_aligned).

    time_aligned = False is MLD's layout: the latent tokens are global, the decoder's frame queries are
    positions only. That small model plateaus at the per-clip mean pose (docs/models.md). time_aligned = True
    places latent token i at the centre of the i-th of n_latent equal segments of the clip: the encoder's
    distribution tokens start from a triangular-window average of their segment's frame embeddings, and the
    decoder's frame queries start from the linear interpolation of the latent memory at their time, so
    both directions see local content from the first step. With frames_per_token > 0 (time-invariant
    layout) every token covers that many frames and a clip of T frames has ceil(T / frames_per_token)
    tokens (n_latent = the count at max_frames): a token's duration, and with it every frequency the
    denoiser learns, no longer depends on the requested length. Same tensor names in every layout; the
    distribution tokens of a clip with n < n_latent tokens are rows 0..n-1 (mu) and n_latent..n_latent+n-1
    (logvar) of global_motion_token, the others are masked out."""

    def __init__(self, cfg, dropout=0.1):
        super().__init__()
        self.cfg = dict(cfg)
        self.time_aligned = bool(cfg.get("time_aligned", False))
        self.fpt = int(cfg.get("frames_per_token", 0))
        if self.fpt and not self.time_aligned:
            raise ValueError("frames_per_token needs time_aligned")
        if self.fpt and latent_tokens(cfg["max_frames"], 10 ** 9, self.fpt) != cfg["n_latent"]:
            raise ValueError("n_latent %d must be ceil(max_frames / frames_per_token) = %d"
                             % (cfg["n_latent"], latent_tokens(cfg["max_frames"], 10 ** 9, self.fpt)))
        d, n = cfg["d_model"], cfg["n_latent"]
        self.skel_embedding = nn.Linear(cfg["nfeats"], d)
        self.global_motion_token = _table(2 * n, d, 1.0)
        self.query_pos_encoder = _table(cfg["max_frames"] + 2 * n, d)
        self.encoder = SkipTransformer(d, cfg["n_heads"], cfg["ff_size"], cfg["n_layers"], decoder=False,
                                       final_norm=True, dropout=dropout)
        self.latent_proj = nn.Linear(d, cfg["latent_dim"])
        self.decoder_latent_proj = nn.Linear(cfg["latent_dim"], d)
        self.mem_pos = _table(n, d)
        self.query_pos_decoder = _table(cfg["max_frames"], d)
        self.decoder = SkipTransformer(d, cfg["n_heads"], cfg["ff_size"], cfg["n_layers"], decoder=True,
                                       final_norm=True, dropout=dropout)
        self.final_layer = nn.Linear(d, cfg["nfeats"])

    def tokens_for(self, n_frames):
        """Latent tokens of a clip of n_frames (n_latent unless frames_per_token is set)."""
        return latent_tokens(n_frames, self.cfg["n_latent"], self.fpt)

    def token_mask(self, lengths, n_tokens):
        return token_mask(lengths, n_tokens, self.cfg["n_latent"], self.fpt)

    def encode(self, x, mask=None):
        """x [B, T, nfeats] normalised features, mask [B, T] True = valid frame.
        Returns mu, logvar [B, tokens_for(T), latent_dim] (rows past a clip's own token count are zero)."""
        b, t, _ = x.shape
        nmax = self.cfg["n_latent"]
        n = self.tokens_for(t)
        lengths = self._lengths(b, t, mask)
        h = self.skel_embedding(x)
        rows = torch.cat([torch.arange(n), nmax + torch.arange(n)])
        dist = self.global_motion_token[rows] + self.query_pos_encoder[rows]
        tokens = torch.cat([dist[None].expand(b, -1, -1), h + self.query_pos_encoder[None, 2 * nmax: 2 * nmax + t]], 1)
        if self.time_aligned:
            pooled = torch.einsum("bnt,btd->bnd", self._pooling(lengths, n, t, h.dtype), h)
            # mu token i and logvar token i both start from segment i's frames
            tokens = torch.cat([tokens[:, : 2 * n] + torch.cat([pooled, pooled], dim=1), tokens[:, 2 * n:]], dim=1)
        pad = None
        tmask = None
        if mask is not None:
            tmask = self.token_mask(lengths, n)
            pad = torch.cat([~tmask, ~tmask, ~mask], dim=1)
        out = self.encoder(tokens, key_padding_mask=pad)
        dist = self.latent_proj(out[:, : 2 * n])
        mu, logvar = dist[:, :n], dist[:, n:]
        if tmask is not None:
            keep = tmask[..., None].to(mu.dtype)
            mu, logvar = mu * keep, logvar * keep
        return mu, logvar

    def decode(self, z, n_frames, mask=None):
        """z [B, tokens_for(n_frames), latent_dim] -> features [B, T, nfeats]; padded frames are zeroed."""
        b, n = z.shape[0], z.shape[1]
        if n != self.tokens_for(n_frames):
            raise ValueError("decode: %d latent tokens for %d frames, expected %d" % (n, n_frames, self.tokens_for(n_frames)))
        lengths = self._lengths(b, n_frames, mask)
        mem = self.decoder_latent_proj(z) + self.mem_pos[None, :n]
        queries = self.query_pos_decoder[None, :n_frames].expand(b, -1, -1)
        if self.time_aligned:
            align = self._alignment(lengths, n, n_frames, mem.dtype)
            queries = queries + torch.einsum("btn,bnd->btd", align, mem)
        pad = None if mask is None else ~mask
        mem_pad = None if mask is None or not self.fpt else ~self.token_mask(lengths, n)
        h = self.decoder(queries, memory=mem, key_padding_mask=pad, memory_key_padding_mask=mem_pad)
        out = self.final_layer(h)
        if mask is not None:
            out = out * mask[..., None].to(out.dtype)
        return out

    def _lengths(self, b, t, mask):
        return [t] * b if mask is None else [int(v) for v in mask.sum(1)]

    def _alignment(self, lengths, n, t, dtype):
        """[B, t, n]: per clip, time_alignment over its valid frames and tokens (other entries zero)."""
        out = torch.zeros(len(lengths), t, n, dtype=dtype)
        for j, length in enumerate(lengths):
            nj = self.tokens_for(length)
            out[j, :length, :nj] = time_alignment(length, nj, self.fpt).to(dtype)
        return out

    def _pooling(self, lengths, n, t, dtype):
        """[B, n, t]: per clip, time_pooling over its valid frames and tokens (other entries zero)."""
        out = torch.zeros(len(lengths), n, t, dtype=dtype)
        for j, length in enumerate(lengths):
            nj = self.tokens_for(length)
            out[j, :nj, :length] = time_pooling(length, nj, self.fpt).to(dtype)
        return out


# --------------------------------------------------------------------------------------------------
# Text encoder (small, trained here) and its tokeniser
# --------------------------------------------------------------------------------------------------
_WORD = re.compile(r"[a-z]+")


def tokenize(text):
    """Lower-case words; everything that is not a-z separates words."""
    return _WORD.findall(text.lower())


class Vocabulary:
    PAD, UNK = 0, 1

    def __init__(self, words):
        self.words = ["<pad>", "<unk>"] + sorted(set(words))
        self.index = {w: i for i, w in enumerate(self.words)}

    def encode(self, text, max_words, word_map=None):
        """Returns (ids, unknown_words). Raises ValueError for empty text or too many words. `word_map`
        ({word: vocabulary word}, a model's word_map.json "map") replaces words outside the vocabulary."""
        words = tokenize(text)
        if not words:
            raise ValueError("text %r has no words" % text)
        if len(words) > max_words:
            raise ValueError("text has %d words, the model takes at most %d" % (len(words), max_words))
        word_map = word_map or {}
        read = [w if w in self.index else word_map.get(w, w) for w in words]
        ids = [self.index.get(w, self.UNK) for w in read]
        unknown = [w for w in read if w not in self.index]
        return ids, unknown


class TextEncoder(nn.Module):
    """Token embedding + learned positions + skip transformer encoder, masked mean pool, projection.
    cfg keys: vocab_size, d_model, n_heads, ff_size, n_layers, max_words, text_dim."""

    def __init__(self, cfg, dropout=0.1):
        super().__init__()
        self.cfg = dict(cfg)
        d = cfg["d_model"]
        self.token_embedding = nn.Parameter(torch.randn(cfg["vocab_size"], d) * 0.1)
        self.pos = _table(cfg["max_words"], d)
        self.encoder = SkipTransformer(d, cfg["n_heads"], cfg["ff_size"], cfg["n_layers"], decoder=False,
                                       final_norm=True, dropout=dropout)
        self.out_proj = nn.Linear(d, cfg["text_dim"])

    def forward(self, ids, mask):
        """ids [B, W] long, mask [B, W] True = real word. Returns [B, text_dim]."""
        w = ids.shape[1]
        h = self.token_embedding[ids] + self.pos[None, :w]
        h = self.encoder(h, key_padding_mask=~mask)
        m = mask[..., None].to(h.dtype)
        pooled = (h * m).sum(1) / m.sum(1).clamp(min=1.0)
        return self.out_proj(pooled)


# --------------------------------------------------------------------------------------------------
# Latent denoiser (MotionLCM V2 layout) and Phase ControlNet
# --------------------------------------------------------------------------------------------------
class Denoiser(nn.Module):
    """Tokens [latent tokens, time token, text token] + positions -> skip transformer encoder.

    cfg keys: n_latent, latent_dim, d_model, n_heads, ff_size, n_layers, text_dim, time_dim,
    guidance_dim (0: no guidance embedding; LCM students have it).
    `timesteps` is the value fed to the sinusoid: the DDPM step (0..999) or 1000 * t for flow.
    with_head=False builds the ControlNet trunk (no final norm, no latent_post)."""

    def __init__(self, cfg, with_head=True, dropout=0.1):
        super().__init__()
        self.cfg = dict(cfg)
        d = cfg["d_model"]
        self.latent_pre = nn.Linear(cfg["latent_dim"], d)
        self.time_linear_1 = nn.Linear(cfg["time_dim"], d)
        self.time_linear_2 = nn.Linear(d, d)
        if cfg.get("guidance_dim", 0):
            self.cond_proj = nn.Linear(cfg["guidance_dim"], cfg["time_dim"], bias=False)
            nn.init.zeros_(self.cond_proj.weight)
        else:
            self.cond_proj = None
        self.text_proj = nn.Linear(cfg["text_dim"], d)
        self.query_pos = _table(cfg["n_latent"] + 2, d)
        self.transformer = SkipTransformer(d, cfg["n_heads"], cfg["ff_size"], cfg["n_layers"], decoder=False,
                                           final_norm=with_head, dropout=dropout)
        self.latent_post = nn.Linear(d, cfg["latent_dim"]) if with_head else None

    def tokens(self, z, timesteps, text_emb, guidance=None):
        """z [B, n, latent_dim] with n <= n_latent (fewer tokens: a shorter clip of a time-invariant VAE):
        latent token i takes query_pos[i], the time and text tokens always query_pos[n_latent], [n_latent + 1]."""
        b, n = z.shape[0], z.shape[1]
        nmax = self.cfg["n_latent"]
        if n > nmax:
            raise ValueError("denoiser: %d latent tokens, the model takes at most %d" % (n, nmax))
        temb = timestep_sinusoid(timesteps.to(z.dtype), self.cfg["time_dim"]).to(z.dtype)
        if self.cond_proj is not None:
            if guidance is None:
                raise ValueError("this denoiser embeds the guidance scale: pass guidance")
            temb = temb + self.cond_proj(guidance_scale_embedding(guidance.to(z.dtype), self.cfg["guidance_dim"]))
        temb = self.time_linear_2(F.silu(self.time_linear_1(temb)))
        x = torch.cat([self.latent_pre(z), temb[:, None], self.text_proj(text_emb)[:, None]], dim=1)
        pos = torch.cat([self.query_pos[:n], self.query_pos[nmax:]])
        return x + pos[None]

    @staticmethod
    def padding_mask(tmask):
        """[B, n] True = valid latent token -> key padding mask [B, n + 2] (True = ignore) for the tokens."""
        if tmask is None:
            return None
        return torch.cat([~tmask, torch.zeros(tmask.shape[0], 2, dtype=torch.bool)], dim=1)

    def forward(self, z, timesteps, text_emb, guidance=None, residuals=None, tmask=None):
        """z [B, n, latent_dim] -> epsilon (diffusion) or velocity (flow), same shape. tmask [B, n] True = valid
        token (batches of clips with different token counts); None = all valid."""
        h = self.transformer(self.tokens(z, timesteps, text_emb, guidance), residuals=residuals,
                             key_padding_mask=self.padding_mask(tmask))
        return self.latent_post(h[:, : z.shape[1]])


class PhaseEncoder(nn.Module):
    """P [B, T, phase_dim] -> g [B, n, latent_dim]: Conv1d stack (kernel 3, SiLU), masked adaptive average
    pooling over time into one bin per latent token, projection head. cfg keys: phase_dim, channels (list),
    kernel, n_latent, latent_dim, optional frames_per_token (the VAE's: n = latent_tokens(T, ...))."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = dict(cfg)
        chans = [cfg["phase_dim"]] + list(cfg["channels"])
        k = cfg["kernel"]
        self.convs = nn.ModuleList([nn.Conv1d(chans[i], chans[i + 1], k, padding=k // 2) for i in range(len(chans) - 1)])
        self.proj = nn.Linear(chans[-1], cfg["latent_dim"])

    def tokens_for(self, n_frames):
        return latent_tokens(n_frames, self.cfg["n_latent"], self.cfg.get("frames_per_token", 0))

    def forward(self, phase, lengths):
        """phase [B, T, phase_dim] (zero past each length), lengths [B] long. Returns [B, tokens_for(T),
        latent_dim]; rows past a clip's own token count are zero."""
        b, t, _ = phase.shape
        mask = (torch.arange(t, device=phase.device)[None] < lengths[:, None]).to(phase.dtype)[:, None]
        h = phase.transpose(1, 2)
        for conv in self.convs:
            h = F.silu(conv(h)) * mask  # re-zero past the end: equals zero padding at batch size 1
        n = self.tokens_for(t)
        out = torch.zeros(b, n, self.cfg["latent_dim"], dtype=phase.dtype)
        for i in range(b):
            ni = self.tokens_for(int(lengths[i]))
            out[i, :ni] = self.proj(adaptive_avg_pool(h[i, :, : int(lengths[i])], ni).t())
        return out


def adaptive_avg_pool(x, n):
    """x [C, T] -> [C, n]; bin i covers [floor(i T / n), ceil((i + 1) T / n)) as torch.adaptive_avg_pool1d."""
    return F.adaptive_avg_pool1d(x[None], n)[0]


class PhaseControlNet(nn.Module):
    """Phase encoder + control MLP + mirrored denoiser trunk + zero-initialised block projections.

    cfg: {"denoiser": denoiser cfg, "phase_encoder": phase encoder cfg, "cond_hidden": int}."""

    def __init__(self, cfg, dropout=0.1):
        super().__init__()
        self.cfg = dict(cfg)
        dcfg = cfg["denoiser"]
        d, ld = dcfg["d_model"], dcfg["latent_dim"]
        hid = cfg["cond_hidden"]
        self.phase_encoder = PhaseEncoder(cfg["phase_encoder"])
        self.cond_mlp_1 = nn.Linear(ld, hid)
        self.cond_mlp_2 = nn.Linear(hid, hid)
        # Not zero-initialised: the block projections below already make the untrained ControlNet an exact
        # identity, and zeroing this layer too left the phase path without gradient for a whole (short)
        # training run: the first shipped ControlNet learned a constant residual that ignored the phase.
        self.cond_mlp_3 = nn.Linear(hid, ld)
        self.controlnet = Denoiser(dcfg, with_head=False, dropout=dropout)
        self.controlnet_blocks = nn.ModuleList([nn.Linear(d, d) for _ in range(dcfg["n_layers"])])
        for lin in self.controlnet_blocks:
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def init_from_backbone(self, backbone):
        """Copy the backbone's trunk weights (everything but the final norm and latent_post)."""
        own = self.controlnet.state_dict()
        src = {k: v for k, v in backbone.state_dict().items() if k in own}
        missing = set(own) - set(src)
        if missing:
            raise ValueError("backbone lacks ControlNet tensors: %s" % sorted(missing))
        self.controlnet.load_state_dict(src)

    def control_embedding(self, phase, lengths):
        """MLP(g) with g = phase_encoder(P): [B, n, latent_dim] (n latent tokens of T frames), added to z_t."""
        g = self.phase_encoder(phase, lengths)
        return self.cond_mlp_3(F.silu(self.cond_mlp_2(F.silu(self.cond_mlp_1(g)))))

    def forward(self, z, timesteps, text_emb, control, guidance=None, strength=1.0, tmask=None):
        """control = control_embedding(...) (computed once per generation). Returns n_layers residuals
        [B, n + 2, d]. tmask as Denoiser.forward."""
        h, blocks = self.controlnet.transformer(self.controlnet.tokens(z + control, timesteps, text_emb, guidance),
                                                return_blocks=True, key_padding_mask=Denoiser.padding_mask(tmask))
        return [strength * proj(b) for proj, b in zip(self.controlnet_blocks, blocks)]


# --------------------------------------------------------------------------------------------------
# Body-part periodic autoencoder (DeepPhase PAE), one per body part
# --------------------------------------------------------------------------------------------------
class PeriodicAutoencoder(nn.Module):
    """Input: a centred window of the part's joint velocities, channel-major [B, in_channels, N].
    cfg keys: in_channels, hidden, channels (K), window (N, odd), fps, optional norm ("layer", the default,
    or "none").

    norm "layer" is DeepPhase's LayerNorm over the window after the first convolution of the encoder and of
    the decoder. A LayerNorm over time is scale-invariant per channel, so that extractor's amplitude A does not
    follow the motion's amplitude at all (scaling a part's velocities by 0.5 or 2 leaves A unchanged to 1e-6)
    and its decoder cannot reproduce one either; "none" drops both norms, so A measures the motion."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = dict(cfg)
        c, h, k, n = cfg["in_channels"], cfg["hidden"], cfg["channels"], cfg["window"]
        if n % 2 != 1:
            raise ValueError("phase window must be odd, got %d" % n)
        norm = cfg.get("norm", "layer")
        if norm not in ("layer", "none"):
            raise ValueError("PAE norm must be 'layer' or 'none', got %r" % norm)
        self.enc_conv1 = nn.Conv1d(c, h, n, padding=n // 2)
        self.enc_norm1 = nn.LayerNorm(n) if norm == "layer" else nn.Identity()
        self.enc_conv2 = nn.Conv1d(h, k, n, padding=n // 2)
        self.phase_fc = nn.ModuleList([nn.Linear(n, 2) for _ in range(k)])
        self.dec_conv1 = nn.Conv1d(k, h, n, padding=n // 2)
        self.dec_norm1 = nn.LayerNorm(n) if norm == "layer" else nn.Identity()
        self.dec_conv2 = nn.Conv1d(h, c, n, padding=n // 2)
        seconds = (n - 1) / cfg["fps"]
        # Frequencies of rfft bins 1..N/2 in Hz; window time in seconds, centred on the middle frame.
        self.register_buffer("freqs", torch.fft.rfftfreq(n)[1:] * n / seconds, persistent=False)
        self.register_buffer("args", torch.linspace(-seconds / 2, seconds / 2, n), persistent=False)

    def latent(self, x):
        return self.enc_conv2(F.elu(self.enc_norm1(self.enc_conv1(x))))

    def parameters_of(self, lat):
        """lat [B, K, N] -> A, F, S, B each [B, K] (DeepPhase FFT parameterisation)."""
        n = lat.shape[-1]
        spec = torch.fft.rfft(lat, dim=-1)
        power = spec.real[..., 1:] ** 2 + spec.imag[..., 1:] ** 2
        total = power.sum(-1)
        freq = (self.freqs.to(lat.dtype) * power).sum(-1) / total.clamp(min=1e-12)
        amp = 2.0 * torch.sqrt(total) / n
        offset = spec.real[..., 0] / n
        v = torch.stack([fc(lat[:, i]) for i, fc in enumerate(self.phase_fc)], dim=1)  # [B, K, 2]
        shift = torch.atan2(v[..., 1], v[..., 0]) / (2 * math.pi)
        return amp, freq, shift, offset

    def decode(self, amp, freq, shift, offset):
        t = self.args.to(amp.dtype)
        curves = amp[..., None] * torch.sin(2 * math.pi * (freq[..., None] * t + shift[..., None])) + offset[..., None]
        return self.dec_conv2(F.elu(self.dec_norm1(self.dec_conv1(curves)))), curves

    def forward(self, x):
        lat = self.latent(x)
        p = self.parameters_of(lat)
        y, curves = self.decode(*p)
        return y, lat, curves, p


def centred_windows(v, n):
    """v [B, T, C] -> [B, T, C, n]: for every frame the window centred on it; frames beyond the clip
    repeat the first / last frame (edge replication)."""
    half = n // 2
    padded = torch.cat([v[:, :1].expand(-1, half, -1), v, v[:, -1:].expand(-1, half, -1)], dim=1)
    return padded.unfold(1, n, 1)  # [B, T, C, n]
