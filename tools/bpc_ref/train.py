"""Training of every bpc model, one resumable stage per command.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.train STAGE [--config tools/bpc_ref/configs/shipped.json]
        [--cache cache/motion] [--run runs/shipped] [--threads 1] [--max-minutes M]

Stages, in dependency order: vae, pae and text (independent of each other), denoiser (DDPM), lcm (distilled
from denoiser), flow, augment (after pae: phase-edit augmented Stage II targets), control-lcm, control-flow. Each stage writes runs/<name>/<stage>.pt (checkpoint,
resumed when present) and appends JSON lines to runs/<name>/<stage>.log (step, losses, wall time).
A stage that reaches --max-minutes saves and exits; running the same command again resumes it.
"""
import argparse
import copy
import json
import math
import os
import random
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from .models import MotionVAE, TextEncoder, Vocabulary, Denoiser, PhaseControlNet, latent_tokens
from .nn import timestep_sinusoid
from .phase import PhaseExtractor, PARTS, manifold, part_feature_indices, root_velocity_indices
from .schedule import DDPMSchedule, lcm_boundary
from .skeleton import load_skeleton


# --------------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------------
class MotionData:
    """A split of the processed dataset, normalised, in memory."""

    def __init__(self, cache, split, device="cpu"):
        from .dataset import load_split
        clips = load_split(cache, split)
        self.mean = np.load(os.path.join(cache, "mean.npy")).astype(np.float32)
        self.std = np.load(os.path.join(cache, "std.npy")).astype(np.float32)
        self.feats = [torch.from_numpy((c["features"] - self.mean) / self.std).float() for c in clips]
        self.captions = [list(c["captions"]) for c in clips]
        self.lengths = np.array([f.shape[0] for f in self.feats])
        self.clips = clips

    def __len__(self):
        return len(self.feats)

    def crop_batch(self, batch, crop_min, rng):
        """A batch of equal-length random crops (no padding): the length is drawn from a random clip."""
        anchor = rng.randrange(len(self))
        la = int(self.lengths[anchor])
        length = rng.randint(min(crop_min, la), la)
        pool = np.nonzero(self.lengths >= length)[0]
        idx = [int(pool[rng.randrange(len(pool))]) for _ in range(batch)]
        out = []
        for i in idx:
            s = rng.randint(0, int(self.lengths[i]) - length)
            out.append(self.feats[i][s:s + length])
        return torch.stack(out)

    def padded(self, idx):
        """Whole clips, zero-padded: (x [B, Tmax, F], mask [B, Tmax], lengths [B])."""
        lens = torch.tensor([int(self.lengths[i]) for i in idx])
        x = torch.zeros(len(idx), int(lens.max()), self.feats[0].shape[1])
        for j, i in enumerate(idx):
            x[j, : lens[j]] = self.feats[i]
        mask = torch.arange(x.shape[1])[None] < lens[:, None]
        return x, mask, lens


def build_vocabulary(data):
    words = set()
    from .models import tokenize
    for caps in data.captions:
        for c in caps:
            words.update(tokenize(c))
    return Vocabulary(sorted(words))


def encode_texts(vocab, texts, max_words):
    ids = torch.zeros(len(texts), max_words, dtype=torch.long)
    mask = torch.zeros(len(texts), max_words, dtype=torch.bool)
    for i, t in enumerate(texts):
        tok, _ = vocab.encode(t, max_words)
        ids[i, : len(tok)] = torch.tensor(tok)
        mask[i, : len(tok)] = True
    return ids, mask


# --------------------------------------------------------------------------------------------------
# Stage runner: checkpoint, resume, log, time budget
# --------------------------------------------------------------------------------------------------
class Stage:
    def __init__(self, args, name, modules, opt, total_steps, warmup=0):
        self.args, self.name, self.modules, self.opt = args, name, modules, opt
        self.total_steps = total_steps
        self.warmup = warmup
        self.path = os.path.join(args.run, name + ".pt")
        self.log_path = os.path.join(args.run, name + ".log")
        self.step = 0
        self.wall = 0.0
        self.base_lr = [g["lr"] for g in opt.param_groups]
        if os.path.exists(self.path):
            ck = torch.load(self.path)
            for k, m in modules.items():
                m.load_state_dict(ck["modules"][k])
            if ck.get("opt") is not None:  # a seeded checkpoint (seed_run) has none: fresh optimiser
                opt.load_state_dict(ck["opt"])
            self.step, self.wall = ck["step"], ck["wall"]
            print("[%s] resumed at step %d (%.1f min so far)" % (name, self.step, self.wall / 60), flush=True)
        self.t0 = time.time()
        self.last_save = time.time()
        self.extra = {}

    def set_lr(self):
        """Linear warm-up then cosine decay to 10% of the base rate."""
        s = self.step
        if s < self.warmup:
            f = (s + 1) / self.warmup
        else:
            p = (s - self.warmup) / max(1, self.total_steps - self.warmup)
            f = 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, p)))
        for g, lr in zip(self.opt.param_groups, self.base_lr):
            g["lr"] = lr * f

    def elapsed(self):
        return self.wall + time.time() - self.t0

    def done(self):
        return self.step >= self.total_steps

    def out_of_time(self):
        return self.args.max_minutes is not None and (time.time() - self.t0) > 60 * self.args.max_minutes

    def save(self, final=False):
        ck = {"modules": {k: m.state_dict() for k, m in self.modules.items()}, "opt": self.opt.state_dict(),
              "step": self.step, "wall": self.elapsed(), "final": final}
        ck.update(self.extra)
        torch.save(ck, self.path + ".tmp")
        os.replace(self.path + ".tmp", self.path)
        self.last_save = time.time()

    def log(self, **kv):
        rec = {"step": self.step, "wall_s": round(self.elapsed(), 1)}
        rec.update({k: (round(float(v), 6) if isinstance(v, (float, int, torch.Tensor)) else v) for k, v in kv.items()})
        with open(self.log_path, "a") as f:
            f.write(json.dumps(rec) + "\n")
        print("[%s] %s" % (self.name, json.dumps(rec)), flush=True)

    def tick(self, loss_dict, every=50):
        self.step += 1
        if self.step % every == 0 or self.step == self.total_steps:
            self.log(**loss_dict)
        if time.time() - self.last_save > 120:
            self.save()


def adamw(params, lr, wd=1e-4):
    return torch.optim.AdamW(params, lr=lr, weight_decay=wd)


def load_final(args, name):
    path = os.path.join(args.run, name + ".pt")
    if not os.path.exists(path):
        sys.exit("stage %s has no checkpoint at %s: train it first" % (name, path))
    ck = torch.load(path)
    if not ck.get("final"):
        sys.exit("stage %s is not finished (step %d): run it again to resume" % (name, ck["step"]))
    return ck


# --------------------------------------------------------------------------------------------------
# Stages
# --------------------------------------------------------------------------------------------------
def stage_vae(args, cfg):
    tc = cfg["train"]["vae"]
    data = MotionData(args.cache, "train")
    vae = MotionVAE(cfg["vae"], dropout=tc.get("dropout", 0.1))
    feet = FootLoss(data)
    opt = adamw(vae.parameters(), tc["lr"])
    st = Stage(args, "vae", {"vae": vae}, opt, tc["steps"], warmup=200)
    rng = random.Random(1234 + st.step)
    torch.manual_seed(1234 + st.step)
    vae.train()
    while not st.done() and not st.out_of_time():
        st.set_lr()
        x = data.crop_batch(tc["batch"], tc["crop_min"], rng)
        mu, logvar = vae.encode(x)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        rec = vae.decode(z, x.shape[1])
        l_rec = F.smooth_l1_loss(rec, x)
        kl = 0.5 * torch.mean(mu ** 2 + logvar.exp() - 1 - logvar)
        l_foot = feet.skating(rec, x)
        loss = l_rec + tc["kl_weight"] * kl + tc.get("foot_weight", 0.0) * l_foot
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(vae.parameters(), 1.0)
        opt.step()
        st.tick({"loss": loss.item(), "rec": l_rec.item(), "kl": kl.item(), "foot": l_foot.item(), "T": x.shape[1]})
    if st.done():
        vae.eval()
        st.extra["latent_mean"], st.extra["latent_std"] = latent_stats(vae, data)
        st.save(final=True)
        st.log(event="finished")
    else:
        st.save()


VAE_DECODER_PARTS = ("decoder_latent_proj.", "mem_pos", "query_pos_decoder", "decoder.", "final_layer.")


def stage_vae_decoder(args, cfg, whole=False):
    """Stage `vae-decoder` (after augment): fine-tune the VAE's decoder, the encoder frozen, on the training clips
    and the phase-edit augmented targets (augment.py) alike. The small VAE decodes an amplitude-edited target's
    latent back towards the captured range (waving clips, right arm A x s, log-slope of the root-relative pose
    std: 0.66 for the augmented features, 0.41 after encode -> decode; A x 1.77 came back as x 1.10), so no
    ControlNet could realise a larger edit than that. The encoder, and with it the latent space, its statistics
    and every model trained on it, stay as they are: only what a latent decodes to changes.
    Source: --init (a run's vae.pt) or the run's own vae.pt; writes RUN/vae-decoder.pt while it trains, and the
    finished VAE to RUN/vae.pt (replacing a link to the source).
    whole (stage `vae-augmented`): encoder and decoder both, with the KL term, and new latent statistics: a new
    latent space, so every later stage has to be retrained on it (the decoder alone did not help: the encoder
    maps an amplitude-edited motion close to the captured one, docs/control_training.md finding 8)."""
    name = "vae-augmented" if whole else "vae-decoder"
    tc = {"steps": 1500, "batch": 32, "lr": 1e-4, "aug_frac": 0.5,
          **cfg["train"].get("vae_augmented" if whole else "vae_decoder", {})}
    data = MotionData(args.cache, "train")
    src_path = getattr(args, "init", None) or os.path.join(args.run, "vae.pt")
    src = torch.load(src_path)
    vae = MotionVAE(cfg["vae"], dropout=0.0)
    vae.load_state_dict(src["modules"]["vae"])
    for n, p in vae.named_parameters():
        p.requires_grad_(whole or n.startswith(VAE_DECODER_PARTS))
    dec = [p for p in vae.parameters() if p.requires_grad]
    aug = [it["feats"] for it in torch.load(os.path.join(args.run, "augmented_raw.pt"))["items"]]
    feet = FootLoss(data)
    opt = adamw(dec, tc["lr"])
    st = Stage(args, name, {"vae": vae}, opt, tc["steps"], warmup=50)
    rng = random.Random(77 + st.step)
    torch.manual_seed(77 + st.step)
    vae.train()
    while not st.done() and not st.out_of_time():
        st.set_lr()
        clips = [aug[rng.randrange(len(aug))] if rng.random() < tc["aug_frac"] else data.feats[rng.randrange(len(data))]
                 for _ in range(tc["batch"])]
        x, mask, _ = pad_clips(clips)
        with torch.set_grad_enabled(whole):
            mu, logvar = vae.encode(x, mask)
            z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        rec = vae.decode(z, x.shape[1], mask)
        m = mask[..., None].to(rec.dtype)
        l_rec = (F.smooth_l1_loss(rec, x, reduction="none") * m).sum() / (m.sum() * x.shape[-1])
        l_foot = feet.skating(rec * m, x * m)
        loss = l_rec + cfg["train"]["vae"].get("foot_weight", 0.0) * l_foot
        if whole and tc.get("part_amp_weight", 0.0):
            # each part's motion amplitude (per-joint temporal std of the root-relative `ric` positions, metres)
            # must survive the round trip: the plain reconstruction loss lets a 5-10 cm wave edit blur away
            loss = loss + tc["part_amp_weight"] * part_amplitude_error(rec, x, mask, data)
        if whole:
            tmk = vae.token_mask(mask.sum(1).tolist(), mu.shape[1])[..., None].to(mu.dtype)
            kl = (0.5 * (mu ** 2 + logvar.exp() - 1 - logvar) * tmk).sum() / (tmk.sum() * mu.shape[-1])
            loss = loss + cfg["train"]["vae"]["kl_weight"] * kl
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(dec, 1.0)
        opt.step()
        st.tick({"loss": loss.item(), "rec": l_rec.item(), "foot": l_foot.item()})
    if whole and st.done():
        vae.eval()
        st.extra["latent_mean"], st.extra["latent_std"] = latent_stats(vae, data)
    elif not whole:
        st.extra["latent_mean"], st.extra["latent_std"] = src["latent_mean"], src["latent_std"]
    st.extra["decoder_source"] = src_path
    st.save(final=st.done())
    if st.done():
        ck = torch.load(st.path)
        tmp = os.path.join(args.run, "vae.pt.tmp")
        torch.save({**ck, "final": True}, tmp)
        os.replace(tmp, os.path.join(args.run, "vae.pt"))
        st.log(event="finished")


def part_amplitude_error(rec, x, mask, data, ric=(4, 64)):
    """Mean |std_t(rec) - std_t(x)| (metres) over the joints' root-relative positions (the `ric` slice of the
    features, docs/data.md), valid frames only; rec, x normalised [B, T, 257], mask [B, T]."""
    lo, hi = ric
    mean = torch.from_numpy(data.mean[lo:hi]).to(rec.dtype)
    std = torch.from_numpy(data.std[lo:hi]).to(rec.dtype)
    m = mask[..., None].to(rec.dtype)
    n = m.sum(1).clamp(min=2.0)

    def temporal_std(f):
        p = f[..., lo:hi] * std + mean
        mu = (p * m).sum(1) / n
        return ((((p - mu[:, None]) ** 2) * m).sum(1) / (n - 1)).clamp(min=1e-10).sqrt()
    return (temporal_std(rec) - temporal_std(x)).abs().mean()


class FootLoss:
    """MDM-style foot-skating term on decoded features: the decoded velocity of the foot joints (Foot_L,
    Toes_L, Foot_R, Toes_R; local_vel, m/frame) on frames where the real clip's foot contact is on, as a
    mean absolute speed in units of the contact threshold (sqrt(0.002) m/frame)."""

    FOOT_JOINTS = (15, 16, 19, 20)   # data/skeleton.json "foot_contact" order
    VEL0, CONTACT0 = 184, 247        # feature slices (docs/data.md)

    def __init__(self, data):
        self.cols = torch.tensor([self.VEL0 + 3 * j + c for j in self.FOOT_JOINTS for c in range(3)])
        self.mean = torch.from_numpy(data.mean)
        self.std = torch.from_numpy(data.std)
        self.scale = math.sqrt(0.002)

    def skating(self, rec, x):
        vel = (rec[..., self.cols] * self.std[self.cols] + self.mean[self.cols]).reshape(*rec.shape[:2], 4, 3)
        contact = (x[..., self.CONTACT0:self.CONTACT0 + 4] * self.std[self.CONTACT0:self.CONTACT0 + 4]
                   + self.mean[self.CONTACT0:self.CONTACT0 + 4]) > 0.5
        speed = vel.norm(dim=-1) / self.scale
        c = contact.to(speed.dtype)
        return (speed * c).sum() / c.sum().clamp(min=1.0)


def pad_clips(feats):
    """List of [T_i, F] -> (x [B, Tmax, F] zero-padded, mask [B, Tmax], lengths [B])."""
    lens = torch.tensor([f.shape[0] for f in feats])
    x = torch.zeros(len(feats), int(lens.max()), feats[0].shape[1])
    for j, f in enumerate(feats):
        x[j, : f.shape[0]] = f
    return x, torch.arange(x.shape[1])[None] < lens[:, None], lens


@torch.no_grad()
def encode_all(vae, data, batch=32):
    """mu, logvar [N, n_latent, latent_dim] and token mask [N, n_latent] of every clip of `data` (a MotionData or
    a list of normalised feature tensors; whole clips, masks for padding; a time-invariant VAE gives a clip
    fewer tokens than n_latent: the rest are zero and masked)."""
    vae.eval()
    feats = data.feats if hasattr(data, "feats") else data
    n = vae.cfg["n_latent"]
    mus, lvs = [], []
    for i in range(0, len(feats), batch):
        x, mask, _ = pad_clips(feats[i:i + batch])
        mu, lv = vae.encode(x, mask)
        pad = (0, 0, 0, n - mu.shape[1])
        mus.append(F.pad(mu, pad))
        lvs.append(F.pad(lv, pad))
    tmask = vae.token_mask([f.shape[0] for f in feats], n)
    return torch.cat(mus), torch.cat(lvs), tmask


def latent_stats(vae, data):
    """Per-token statistics [n_latent, latent_dim]; a time-invariant VAE shares one statistic per channel over
    every valid token (repeated over the rows), so that no token position is special."""
    mu, _, tmask = encode_all(vae, data)
    if not vae.fpt:
        return mu.mean(0), mu.std(0).clamp(min=1e-3)
    v = mu[tmask]  # [n_valid, latent_dim]
    n = mu.shape[1]
    return v.mean(0).expand(n, -1).clone(), v.std(0).clamp(min=1e-3).expand(n, -1).clone()


def masked_mse(pred, target, tmask):
    """Mean squared error over the valid latent tokens (tmask [B, n] True = valid)."""
    m = tmask[..., None].to(pred.dtype)
    return (((pred - target) ** 2) * m).sum() / (m.sum() * pred.shape[-1]).clamp(min=1.0)


class LatentSet:
    """Posterior (mu, logvar) of every clip, normalised with the VAE's latent stats when sampled."""

    def __init__(self, args, data):
        ck = load_final(args, "vae")
        self.vae = MotionVAE(json.load(open(args.config))["vae"])
        self.vae.load_state_dict(ck["modules"]["vae"])
        self.vae.eval()
        for p in self.vae.parameters():
            p.requires_grad_(False)
        self.mean, self.std = ck["latent_mean"], ck["latent_std"]
        cache = os.path.join(args.run, "latents.pt")
        if os.path.exists(cache) and torch.load(cache)["n"] == len(data) and "tmask" in torch.load(cache):
            c = torch.load(cache)
            self.mu, self.logvar, self.tmask = c["mu"], c["logvar"], c["tmask"]
        else:
            self.mu, self.logvar, self.tmask = encode_all(self.vae, data)
            torch.save({"n": len(data), "mu": self.mu, "logvar": self.logvar, "tmask": self.tmask}, cache)

    def sample(self, idx):
        """Normalised z [B, n, latent_dim] and token mask [B, n] of clips idx, n = the largest token count among
        them (rows past a clip's own count are zero and masked)."""
        return self.sample_from(self.mu, self.logvar, self.tmask, idx)

    def sample_from(self, mu, logvar, tmask, idx):
        """As sample, from any posterior table (e.g. the augmented Stage II targets)."""
        tmask = tmask[idx]
        n = int(tmask.sum(1).max())
        tmask = tmask[:, :n]
        mu, lv = mu[idx][:, :n], logvar[idx][:, :n]
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * lv)
        z = (z - self.mean[:n]) / self.std[:n]
        return z * tmask[..., None].to(z.dtype), tmask

    def crop(self, z, tmask, prob, min_tokens, rng):
        """Token crops of a normalised batch (train.flow.crop_prob / crop_min_tokens): each sample with probability
        `prob` is cut to a random run of at least min_tokens of its valid tokens, moved to the start. The latent
        is time-invariant (token i covers frames [4 i, 4 i + 4)), so a run of tokens is the latent of a shorter
        motion that may start mid-movement; the statistics are per token position, so the run is
        de-normalised at its old positions and normalised at its new ones. Returns (z, tmask), trimmed."""
        if prob <= 0:
            return z, tmask
        n = z.shape[1]
        raw = z * self.std[:n] + self.mean[:n]
        out, mask = torch.zeros_like(raw), torch.zeros_like(tmask)
        for i in range(z.shape[0]):
            valid = int(tmask[i].sum())
            if rng.random() < prob and valid > min_tokens:
                length = rng.randint(min_tokens, valid)
                a = rng.randint(0, valid - length)
            else:
                length, a = valid, 0
            out[i, :length] = raw[i, a:a + length]
            mask[i, :length] = True
        m = int(mask.sum(1).max())
        z = (out[:, :m] - self.mean[:m]) / self.std[:m]
        return z * mask[:, :m, None].to(z.dtype), mask[:, :m]

    def decode(self, z_norm, n_frames, mask=None):
        n = z_norm.shape[1]
        return self.vae.decode(z_norm * self.std[:n] + self.mean[:n], n_frames, mask)


class Captions:
    """Random caption per clip, tokenised."""

    def __init__(self, data, vocab, max_words):
        self.data, self.vocab, self.max_words = data, vocab, max_words

    def batch(self, idx, rng):
        texts = [rng.choice(self.data.captions[i]) for i in idx]
        return encode_texts(self.vocab, texts, self.max_words)


def text_cfg(cfg, vocab):
    return dict(cfg["text_encoder"], vocab_size=len(vocab.words))


BACKBONES = ("ddpm", "lcm", "flow")


def denoiser_cfg(cfg, guidance_dim=0, backbone="ddpm"):
    """The denoiser config of one backbone: `denoiser` (shared by the DDPM backbone and its LCM student, which
    starts from its weights) with `flow_denoiser`'s keys on top for the flow backbone, so that the flow backbone
    can be larger than the other two (configs/shipped.json: d_model 192; docs/models.md "A larger flow backbone")."""
    if backbone not in BACKBONES:
        raise ValueError("backbone must be one of %s, got %r" % (BACKBONES, backbone))
    sizes = dict(cfg["denoiser"], **(cfg.get("flow_denoiser", {}) if backbone == "flow" else {}))
    return dict(sizes, n_latent=cfg["vae"]["n_latent"], latent_dim=cfg["vae"]["latent_dim"],
                text_dim=cfg["text_encoder"]["text_dim"], guidance_dim=guidance_dim)


def init_positions_(den, tc):
    """`positions` "sinusoid" in a backbone stage's config: the denoiser's position table (latent tokens, then the
    time and text tokens) starts as the sinusoid table of the positions 0..n_latent+1 instead of N(0, 0.02^2).
    With the small random table the trained backbones were nearly blind to token order (shuffling the latent
    tokens of a noised walk changed the flow backbone's clean-latent prediction by 0.10 of its squared size at
    t = 0.6; bpc_ref.backbone_check), so they
    generated a set of tokens rather than a sequence: sampled walk latents had a flat temporal spectrum where
    real ones peak at the gait's 0.38 cycles/token. The table stays trainable and is exported like any other."""
    kind = tc.get("positions", "random")
    if kind == "random":
        return
    if kind != "sinusoid":
        raise ValueError("train config: positions must be 'random' or 'sinusoid', got %r" % kind)
    n, d = den.query_pos.shape
    with torch.no_grad():
        den.query_pos.copy_(timestep_sinusoid(torch.arange(n, dtype=torch.float32), d, max_period=float(tc.get(
            "positions_max_period", 10000.0))))


def drop_text(emb, p, gen=None):
    keep = (torch.rand(emb.shape[0], generator=gen) >= p).to(emb.dtype)[:, None]
    return emb * keep  # the unconditional embedding is the zero vector


def stage_text(args, cfg):
    """Text encoder, trained to recognise the content and the style label behind each caption (cross-entropy
    on two linear heads over the pooled embedding), so that paraphrases of one label pair embed close
    together. The heads are discarded; the encoder is then frozen for every backbone."""
    tc = cfg["train"]["text"]
    data = MotionData(args.cache, "train")
    vocab = build_vocabulary(data)
    contents = sorted({c["content"] for c in data.clips})
    styles = sorted({c["style"] for c in data.clips})
    pairs = [(cap, contents.index(c["content"]), styles.index(c["style"])) for c, caps in zip(data.clips, data.captions)
             for cap in caps]
    text = TextEncoder(text_cfg(cfg, vocab))
    d = cfg["text_encoder"]["text_dim"]
    heads = torch.nn.ModuleDict({"content": torch.nn.Linear(d, len(contents)), "style": torch.nn.Linear(d, len(styles))})
    opt = adamw(list(text.parameters()) + list(heads.parameters()), tc["lr"])
    st = Stage(args, "text", {"text": text, "heads": heads}, opt, tc["steps"], warmup=100)
    st.extra.update(vocab=vocab.words, contents=contents, styles=styles)
    rng = random.Random(21 + st.step)
    torch.manual_seed(21 + st.step)
    text.train()
    while not st.done() and not st.out_of_time():
        st.set_lr()
        batch = [pairs[rng.randrange(len(pairs))] for _ in range(tc["batch"])]
        ids, mask = encode_texts(vocab, [b[0] for b in batch], cfg["text_encoder"]["max_words"])
        w = int(mask.sum(1).max())
        emb = text(ids[:, :w], mask[:, :w])
        yc = torch.tensor([b[1] for b in batch])
        ys = torch.tensor([b[2] for b in batch])
        lc, ls = heads["content"](emb), heads["style"](emb)
        loss = F.cross_entropy(lc, yc) + F.cross_entropy(ls, ys)
        opt.zero_grad()
        loss.backward()
        opt.step()
        st.tick({"loss": loss.item(), "acc_content": (lc.argmax(1) == yc).float().mean().item(),
                 "acc_style": (ls.argmax(1) == ys).float().mean().item()})
    st.save(final=st.done())


def stage_denoiser(args, cfg):
    """DDPM epsilon-prediction backbone on the frozen text encoder's caption embeddings."""
    tc = cfg["train"]["denoiser"]
    data = MotionData(args.cache, "train")
    lat = LatentSet(args, data)
    text, vocab, _ = frozen_text(args, cfg)
    embs = caption_embeddings(text, vocab, data, cfg["text_encoder"]["max_words"])
    den = Denoiser(denoiser_cfg(cfg))
    init_positions_(den, tc)
    opt = adamw(den.parameters(), tc["lr"])
    st = Stage(args, "denoiser", {"denoiser": den}, opt, tc["steps"], warmup=300)
    sched = DDPMSchedule()
    rng = random.Random(99 + st.step)
    torch.manual_seed(99 + st.step)
    den.train()
    while not st.done() and not st.out_of_time():
        st.set_lr()
        idx = [rng.randrange(len(data)) for _ in range(tc["batch"])]
        z0, tmask = lat.sample(idx)
        emb = drop_text(pick_embeddings(embs, idx, rng), tc["uncond_prob"])
        t = torch.randint(0, 1000, (len(idx),))
        noise = torch.randn_like(z0)
        zt = sched.add_noise(z0, noise, t)
        loss = masked_mse(den(zt, t.float(), emb, tmask=tmask), noise, tmask)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(den.parameters(), 1.0)
        opt.step()
        st.tick({"loss": loss.item()})
    st.save(final=st.done())


def frozen_text(args, cfg):
    ck = load_final(args, "text")
    vocab = Vocabulary([])
    vocab.words = ck["vocab"]
    vocab.index = {w: i for i, w in enumerate(vocab.words)}
    text = TextEncoder(text_cfg(cfg, vocab))
    text.load_state_dict(ck["modules"]["text"])
    text.eval()
    return text, vocab, ck


@torch.no_grad()
def caption_embeddings(text, vocab, data, max_words):
    """All captions of every clip embedded once: list per clip of [n_caps, text_dim]."""
    out = []
    for caps in data.captions:
        ids, mask = encode_texts(vocab, caps, max_words)
        out.append(text(ids, mask))
    return out


def pick_embeddings(embs, idx, rng):
    return torch.stack([embs[i][rng.randrange(embs[i].shape[0])] for i in idx])


def flow_as_vp_teacher(flow, zt, t, emb, abar, tmask=None):
    """The (epsilon, x0) prediction of a rectified-flow backbone for a DDPM-noised latent zt = a x0 + b eps at
    steps t (a = sqrt(abar_t), b = sqrt(1 - abar_t)): the two paths differ only by a scale, zt / (a + b) =
    (1 - s) x0 + s eps with s = b / (a + b), so the flow's velocity v = eps - x0 at flow time s gives
    x0 = x_s - s v and eps = x_s + (1 - s) v (exact for a flow that predicts the true velocity)."""
    a = abar[t].sqrt()[:, None, None]
    b = (1 - abar[t]).sqrt()[:, None, None]
    s = b / (a + b)
    xs = zt / (a + b)
    v = flow(xs, 1000 * s[:, 0, 0], emb, tmask=tmask)
    return xs + (1 - s) * v, xs - s * v


def stage_lcm(args, cfg):
    """Latent consistency distillation (MotionLCM recipe, DDIM solver, skip k) of a teacher: the DDPM backbone, or
    with train.lcm.teacher "flow" the rectified-flow backbone read on the DDPM path (flow_as_vp_teacher). The
    student starts from the DDPM backbone's weights either way (same epsilon output)."""
    tc, lc = cfg["train"]["lcm"], cfg["lcm"]
    teacher_kind = tc.get("teacher", "ddpm")
    if teacher_kind not in ("ddpm", "flow"):
        sys.exit("train.lcm.teacher must be 'ddpm' or 'flow', got %r" % teacher_kind)
    data = MotionData(args.cache, "train")
    lat = LatentSet(args, data)
    text, vocab, ck = frozen_text(args, cfg)
    den_ck = load_final(args, "denoiser")
    teacher = Denoiser(denoiser_cfg(cfg, backbone=teacher_kind))
    if teacher_kind == "flow":
        teacher.load_state_dict(load_final(args, "flow")["modules"]["flow"])
    else:
        teacher.load_state_dict(den_ck["modules"]["denoiser"])
    teacher.eval()
    student = Denoiser(denoiser_cfg(cfg, lc["guidance_dim"]))
    missing = student.load_state_dict(den_ck["modules"]["denoiser"], strict=False)
    assert set(missing.missing_keys) == {"cond_proj.weight"}, missing
    ema = copy.deepcopy(student)
    for p in list(teacher.parameters()) + list(ema.parameters()):
        p.requires_grad_(False)
    opt = adamw(student.parameters(), tc["lr"])
    st = Stage(args, "lcm", {"student": student, "ema": ema}, opt, tc["steps"], warmup=100)
    embs = caption_embeddings(text, vocab, data, cfg["text_encoder"]["max_words"])
    sched = DDPMSchedule()
    abar = sched.alphas_cumprod.float()
    k = lc["ddim_k"]
    rng = random.Random(7 + st.step)
    torch.manual_seed(7 + st.step)
    student.train()

    def boundary(t):
        cs, co = zip(*[lcm_boundary(int(x)) for x in t])
        return torch.tensor(cs)[:, None, None], torch.tensor(co)[:, None, None]

    def x0_of(z, eps, t):
        a = abar[t][:, None, None]
        return (z - (1 - a).sqrt() * eps) / a.sqrt()

    while not st.done() and not st.out_of_time():
        st.set_lr()
        b = tc["batch"]
        idx = [rng.randrange(len(data)) for _ in range(b)]
        z0, tmask = lat.sample(idx)
        emb = pick_embeddings(embs, idx, rng)
        n = torch.randint(1, 1000 // k + 1, (b,))
        t = n * k - 1                       # 99, 199, ..., 999
        t_prev = (t - k).clamp(min=0)
        w = lc["w_min"] + (lc["w_max"] - lc["w_min"]) * torch.rand(b)
        zt = sched.add_noise(z0, torch.randn_like(z0), t)
        cs, co = boundary(t)
        pred = co * x0_of(zt, student(zt, t.float(), emb, w, tmask=tmask), t) + cs * zt
        with torch.no_grad():
            if teacher_kind == "flow":
                eps_c, x0_c = flow_as_vp_teacher(teacher, zt, t, emb, abar, tmask)
                eps_u, x0_u = flow_as_vp_teacher(teacher, zt, t, torch.zeros_like(emb), abar, tmask)
            else:
                eps_c = teacher(zt, t.float(), emb, tmask=tmask)
                eps_u = teacher(zt, t.float(), torch.zeros_like(emb), tmask=tmask)
                x0_c, x0_u = x0_of(zt, eps_c, t), x0_of(zt, eps_u, t)
            x0 = x0_c + w[:, None, None] * (x0_c - x0_u)
            eps = eps_c + w[:, None, None] * (eps_c - eps_u)
            ap = abar[t_prev][:, None, None]
            z_prev = ap.sqrt() * x0 + (1 - ap).sqrt() * eps
            z_prev = torch.where((t - k < 0)[:, None, None], x0, z_prev)
            cs_p, co_p = boundary(t_prev)
            target = co_p * x0_of(z_prev, ema(z_prev, t_prev.float(), emb, w, tmask=tmask), t_prev) + cs_p * z_prev
            target = torch.where((t - k < 0)[:, None, None], x0, target)
        c = lc["huber_c"]
        m = tmask[..., None].to(pred.dtype)
        loss = ((torch.sqrt((pred - target) ** 2 + c * c) - c) * m).sum() / (m.sum() * pred.shape[-1])
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(student.parameters(), 1.0)
        opt.step()
        with torch.no_grad():
            for pe, ps in zip(ema.parameters(), student.parameters()):
                pe.mul_(lc["ema"]).add_(ps.detach(), alpha=1 - lc["ema"])
        st.tick({"loss": loss.item()})
    st.save(final=st.done())


def stage_flow(args, cfg):
    """Rectified-flow backbone (eq. 3-4): z_t = (1 - t) z0 + t noise, target velocity noise - z0."""
    tc = cfg["train"]["flow"]
    data = MotionData(args.cache, "train")
    lat = LatentSet(args, data)
    text, vocab, _ = frozen_text(args, cfg)
    embs = caption_embeddings(text, vocab, data, cfg["text_encoder"]["max_words"])
    flow = Denoiser(denoiser_cfg(cfg, backbone="flow"))
    init_positions_(flow, tc)
    opt = adamw(flow.parameters(), tc["lr"])
    st = Stage(args, "flow", {"flow": flow}, opt, tc["steps"], warmup=300)
    diff_weight = float(tc.get("diff_weight", 0.0))
    t_shift = float(tc.get("t_shift", 1.0))
    rng = random.Random(5 + st.step)
    torch.manual_seed(5 + st.step)
    flow.train()
    while not st.done() and not st.out_of_time():
        st.set_lr()
        idx = [rng.randrange(len(data)) for _ in range(tc["batch"])]
        z0, tmask = lat.sample(idx)
        z0, tmask = lat.crop(z0, tmask, float(tc.get("crop_prob", 0.0)), int(tc.get("crop_min_tokens", 10)), rng)
        emb = drop_text(pick_embeddings(embs, idx, rng), tc["uncond_prob"])
        t = shift_flow_times(torch.rand(len(idx)), t_shift)
        noise = torch.randn_like(z0)
        zt = (1 - t)[:, None, None] * z0 + t[:, None, None] * noise
        v = flow(zt, 1000 * t, emb, tmask=tmask)
        loss_v = masked_mse(v, noise - z0, tmask)
        loss = loss_v
        logs = {"loss": loss_v.item()}
        if diff_weight > 0:
            loss_d = token_difference_loss(zt - t[:, None, None] * v, z0, tmask)
            loss = loss + diff_weight * loss_d
            logs["diff"] = loss_d.item()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(flow.parameters(), 1.0)
        opt.step()
        st.tick(logs)
    st.save(final=st.done())


def shift_flow_times(u, shift):
    """Training times of the flow stage (`train.flow.t_shift`, default 1 = uniform): u ~ U(0, 1) mapped to
    shift u / (1 + (shift - 1) u), the resolution-dependent time shift of SD3 (Esser et al. 2024). shift > 1
    puts more of the training on high noise, where a sample decides whether a hand oscillates at all
    (backbone_check --waves: the shipped backbone keeps 42 % of the test waves noised to t = 0.6, 27 % from
    t = 0.85). Monotone, fixes 0 and 1; the sampler's uniform Euler grid is unchanged."""
    if shift <= 0 or not math.isfinite(shift):
        raise ValueError(f"train.flow.t_shift must be a positive number, got {shift}")
    if shift == 1.0:
        return u
    return shift * u / (1 + (shift - 1) * u)


def token_difference_loss(x0_hat, z0, tmask):
    """MSE of the clean-latent prediction's token-to-token differences against the real latent's, over pairs of
    valid tokens (train.flow.diff_weight). Its minimiser is the same conditional mean as the velocity loss's; it
    weights the fast (token-to-token) part of the error, where the backbone loses a wave (backbone_check --waves)."""
    m = (tmask[:, 1:] & tmask[:, :-1])[..., None].to(x0_hat.dtype)
    d = (x0_hat[:, 1:] - x0_hat[:, :-1]) - (z0[:, 1:] - z0[:, :-1])
    return ((d ** 2) * m).sum() / (m.sum() * x0_hat.shape[-1]).clamp(min=1.0)


def phase_cfg(cfg):
    skel = json.load(open(os.path.join(os.path.dirname(__file__), "..", "..", "data", "skeleton.json")))
    out = {"parts": part_feature_indices(skel), "with_offset": cfg["phase"]["with_offset"],
           "pae": dict({"hidden": cfg["phase"]["hidden"], "channels": cfg["phase"]["channels"],
                        "window": cfg["phase"]["window"], "fps": cfg["fps"]},
                       **({"norm": cfg["phase"]["norm"]} if "norm" in cfg["phase"] else {}))}
    inp = cfg["phase"].get("input", "velocity")
    if inp not in ("velocity", "root_relative"):
        sys.exit("phase.input must be 'velocity' or 'root_relative', got %r" % inp)
    if inp == "root_relative":
        out["root_relative"] = root_velocity_indices(skel)
    return out


def pae_window(f, centre, half, rate, vel_mean, vel_std, vel_idx):
    """The 2 half + 1 frame window of normalised features f [T, F] centred on frame `centre`, played `rate` times
    as fast: frames centre + k rate (k = -half..half) linearly interpolated, clamped at the clip's ends (edge
    replication, as centred_windows), and the velocity channels vel_idx (per-frame displacements) multiplied by
    rate in raw units (vel_mean / vel_std: their normalisation). rate 1 gives the plain window exactly."""
    t = f.shape[0]
    pos = (centre + rate * torch.arange(-half, half + 1, dtype=torch.float64)).clamp(0, t - 1)
    if rate == 1.0:
        return f[pos.long()]
    lo = pos.floor().long()
    hi = (lo + 1).clamp(max=t - 1)
    w = (pos - lo.double()).float()[:, None]
    win = f[lo] * (1 - w) + f[hi] * w
    raw = win[:, vel_idx] * vel_std + vel_mean
    win[:, vel_idx] = (raw * rate - vel_mean) / vel_std
    return win


def stage_pae(args, cfg):
    """Stage I: one periodic autoencoder per body part, reconstruction of velocity windows (eq. 9)."""
    tc = cfg["train"]["pae"]
    data = MotionData(args.cache, "train")
    ext = PhaseExtractor(phase_cfg(cfg))
    ext.set_input_stats(torch.from_numpy(data.mean), torch.from_numpy(data.std))
    opt = adamw(ext.parameters(), tc["lr"])
    st = Stage(args, "pae", {"extractor": ext}, opt, tc["steps"], warmup=100)
    n = cfg["phase"]["window"]
    half = n // 2
    # Optional time-warp augmentation (train.pae.time_warp [lo, hi], time_warp_prob; off in configs/shipped.json):
    # tried so that the extractor's F follows a slowed-down motion; it did not (docs/control_training.md, "Fifth
    # round"), the option stays for experiments.
    warp, warp_prob = tc.get("time_warp"), tc.get("time_warp_prob", 0.5)
    if warp is not None and not (0 < warp[0] <= warp[1]):
        sys.exit("train.pae.time_warp must be [lo, hi] with 0 < lo <= hi, got %r" % (warp,))
    vel_idx = torch.tensor(sorted({i for p in PARTS for i in ext.cfg["parts"][p]} | set(ext.cfg.get("root_relative") or [])),
                           dtype=torch.long)
    vel_mean, vel_std = torch.from_numpy(data.mean)[vel_idx], torch.from_numpy(data.std)[vel_idx]
    rng = random.Random(3 + st.step)
    torch.manual_seed(3 + st.step)
    while not st.done() and not st.out_of_time():
        st.set_lr()
        wins = []
        for _ in range(tc["batch"]):
            i = rng.randrange(len(data))
            f = data.feats[i]
            c = rng.randrange(f.shape[0])
            rate = 1.0
            if warp and rng.random() < warp_prob:
                rate = math.exp(rng.uniform(math.log(warp[0]), math.log(warp[1])))
            wins.append(pae_window(f, c, half, rate, vel_mean, vel_std, vel_idx))
        x = torch.stack(wins)  # [B, n, F]
        losses = {}
        total = 0.0
        for p in PARTS:
            v = ext.part_input(x, p).transpose(1, 2)  # [B, C, n]
            y, _, _, _ = ext.parts[p](v)
            l = F.mse_loss(y, v)
            losses[p] = l.item()
            total = total + l
        opt.zero_grad()
        total.backward()
        opt.step()
        losses["loss"] = total.item()
        st.tick(losses)
    st.save(final=st.done())


def frozen_extractor(args, cfg):
    ck = load_final(args, "pae")
    ext = PhaseExtractor(phase_cfg(cfg))
    ext.load_state_dict(ck["modules"]["extractor"])
    ext.eval()
    for p in ext.parameters():
        p.requires_grad_(False)
    return ext


@torch.no_grad()
def reference_phases(ext, feats, with_offset):
    """Phase manifold of every clip (list of normalised features), per frame: list of [T, phase_dim]."""
    out = []
    for f in feats:
        params = ext.extract(f[None])
        out.append(manifold({k: v[0] for k, v in params.items()}, with_offset))
    return out


def augmented_raw(args, cfg):
    """Stage `augment`: the original clips' phases and the phase-edit augmented targets (augment.py) in the run
    folder (augmented_raw.pt). Needs only the phase extractor, so it can run while the backbones train."""
    path = os.path.join(args.run, "augmented_raw.pt")
    if os.path.exists(path):
        return torch.load(path)
    from .augment import build_augmented
    tc = cfg["train"]["control"]
    t0 = time.time()
    data = MotionData(args.cache, "train")
    refs, items = build_augmented(data, frozen_extractor(args, cfg), per_clip=tc.get("aug_per_clip", 2),
                                  seed=tc.get("aug_seed", 0), with_offset=cfg["phase"]["with_offset"])
    raw = {"n_clips": len(data), "refs": refs, "items": items}
    torch.save(raw, path + ".tmp")
    os.replace(path + ".tmp", path)
    print("[augment] %d targets from %d clips in %.1f min" % (len(items), len(data), (time.time() - t0) / 60),
          flush=True)
    return raw


def augmented_targets(args, cfg, data, lat):
    """Original phases and the Stage II augmented targets with their VAE posterior, cached (augmented.pt).
    Returns (refs, aug): refs = manifold of every clip; aug = src (clip whose captions a target keeps), edits,
    phase (commanded manifold, list of [T, D]), phase_loss (False for F edits: the extractor's phase advance
    follows a time-warp only weakly), mu / logvar / tmask."""
    path = os.path.join(args.run, "augmented.pt")
    if os.path.exists(path):
        c = torch.load(path)
        return c["refs"], c
    raw = augmented_raw(args, cfg)
    if raw["n_clips"] != len(data):
        sys.exit("augmented_raw.pt was built for %d clips, the train split has %d: delete it" % (raw["n_clips"], len(data)))
    items = raw["items"]
    mu, logvar, tmask = encode_all(lat.vae, [it["feats"] for it in items])
    out = {"refs": raw["refs"], "src": [it["src"] for it in items],
           "edits": [(it["group"], it["kind"], it["value"]) for it in items],
           "phase": [it["phase"] for it in items], "phase_loss": [it["kind"] != "F" for it in items],
           "mu": mu, "logvar": logvar, "tmask": tmask}
    torch.save(out, path + ".tmp")
    os.replace(path + ".tmp", path)
    return out["refs"], out


def controlnet_cfg(cfg, backbone):
    """The config of the Phase ControlNet of `backbone` ("lcm" or "flow"): its trunk is a copy of that backbone."""
    cc = cfg["controlnet"]
    gdim = cfg["lcm"]["guidance_dim"] if backbone == "lcm" else 0
    phase_dim = len(PARTS) * cfg["phase"]["channels"] * (3 if cfg["phase"]["with_offset"] else 2)
    return {"denoiser": denoiser_cfg(cfg, gdim, backbone), "cond_hidden": cc["cond_hidden"],
            "phase_encoder": dict({"phase_dim": phase_dim, "channels": cc["phase_channels"], "kernel": cc["kernel"],
                                   "n_latent": cfg["vae"]["n_latent"], "latent_dim": cfg["vae"]["latent_dim"]},
                                  **({"frames_per_token": cfg["vae"]["frames_per_token"]}
                                     if cfg["vae"].get("frames_per_token") else {}))}


def stage_control(args, cfg, backbone_kind):
    """Stage II: phase encoder + Phase ControlNet on a frozen backbone, L = L_DM + lambda L_phase (eq. 10-11)."""
    tc, cc = cfg["train"]["control"], cfg["controlnet"]
    data = MotionData(args.cache, "train")
    lat = LatentSet(args, data)
    text, vocab, _ = frozen_text(args, cfg)
    embs = caption_embeddings(text, vocab, data, cfg["text_encoder"]["max_words"])
    ext = frozen_extractor(args, cfg)
    with_b = cfg["phase"]["with_offset"]
    # Phase-edit augmentation (tools/bpc_ref/augment.py): targets whose phase the caption does not imply.
    # Pool = original clips then augmented targets; src maps each to the clip whose captions it keeps.
    mu, logvar, tmask_all = lat.mu, lat.logvar, lat.tmask
    src = list(range(len(data)))
    phase_ok = [True] * len(data)
    n_aug = 0
    if tc.get("aug_prob", 0.0) > 0:
        refs, aug = augmented_targets(args, cfg, data, lat)
        n_aug = len(aug["src"])
        mu, logvar = torch.cat([mu, aug["mu"]]), torch.cat([logvar, aug["logvar"]])
        tmask_all = torch.cat([tmask_all, aug["tmask"]])
        refs = list(refs) + aug["phase"]
        src += aug["src"]
        phase_ok += aug["phase_loss"]
    else:
        ref_cache = os.path.join(args.run, "ref_phase.pt")
        if os.path.exists(ref_cache):
            refs = torch.load(ref_cache)
        else:
            refs = reference_phases(ext, data.feats, with_b)
            torch.save(refs, ref_cache)
    if backbone_kind == "lcm":
        backbone = Denoiser(denoiser_cfg(cfg, cfg["lcm"]["guidance_dim"], "lcm"))
        backbone.load_state_dict(load_final(args, "lcm")["modules"]["ema"])
    else:
        backbone = Denoiser(denoiser_cfg(cfg, backbone="flow"))
        backbone.load_state_dict(load_final(args, "flow")["modules"]["flow"])
    backbone.eval()
    for p in backbone.parameters():
        p.requires_grad_(False)
    cn = PhaseControlNet(controlnet_cfg(cfg, backbone_kind))
    cn.init_from_backbone(backbone)
    # The phase path (phase encoder + control MLP) starts from scratch while the trunk starts from the
    # backbone: it gets a larger learning rate so that it develops within a short run.
    fresh = [p for n, p in cn.named_parameters() if n.startswith(("phase_encoder.", "cond_mlp_"))]
    trunk = [p for n, p in cn.named_parameters() if not n.startswith(("phase_encoder.", "cond_mlp_"))]
    opt = torch.optim.AdamW([{"params": trunk, "lr": tc["lr"]},
                             {"params": fresh, "lr": tc["lr"] * tc.get("phase_lr_mult", 1.0)}], weight_decay=1e-4)
    name = "control-" + backbone_kind
    if getattr(args, "init", None) and not os.path.exists(os.path.join(args.run, name + ".pt")):
        # fine-tune from an earlier ControlNet instead of the backbone copy: a training checkpoint (.pt) or an
        # exported model's controlnet_<backbone>.npz (a new machine has only the committed weights)
        if args.init.endswith(".npz"):
            cn.load_state_dict({k: torch.from_numpy(v) for k, v in np.load(args.init).items()})
        else:
            cn.load_state_dict(torch.load(args.init)["modules"]["controlnet"])
        print("[%s] initialised from %s" % (name, args.init), flush=True)
    st = Stage(args, name, {"controlnet": cn}, opt, tc["steps"], warmup=tc["warmup"])
    # Paired edit loss: an amplitude-edited target (scale outside [1/1.16, 1.16]) and its source clip; from
    # the same noisy latent, time and text, the difference of the clean-latent predictions with the edited and
    # the original phase must match the difference of the two latents. An A edit moves the latent by ~1.4 % of its variance, so the plain
    # diffusion loss gains almost nothing from following it (the earlier ControlNet's response to A was
    # uncorrelated with the true latent change: cosine 0.00); this term measures only the phase path's effect.
    # (F edits already respond through the diffusion loss: they move the latent ~10x more.)
    # `pair_kinds` (default A only) widens the pairs to F and S edits; only pairs whose two latents have the
    # same length can be compared token by token (F > 1 shortens a clip, so most of those drop out).
    kinds = tc.get("pair_kinds", ["A"])
    big = lambda e: (abs(e[2]) >= tc.get("pair_min_shift", 0.1) if e[1] == "S"
                     else abs(math.log(e[2])) >= tc.get("pair_min_log_scale", 0.15))
    pairs = [(len(data) + k, s) for k, (s, e) in enumerate(zip(aug["src"], aug["edits"]))
             if e[1] in kinds and big(e)] if n_aug else []
    pairs = [(e, o) for e, o in pairs if torch.equal(tmask_all[e], tmask_all[o])]
    print("[%s] %d edit pairs (%s)" % (name, len(pairs), ",".join(kinds)), flush=True)
    n_pair = min(tc.get("pair_batch", 0), len(pairs))
    lengths = [refs[i].shape[0] for i in range(len(data))]  # identity-loss lengths: the training clips'
    pool = None
    if tc.get("own_pool", 0) and backbone_kind == "lcm":
        path = os.path.join(args.run, "generated_pool_lcm.pt")
        if os.path.exists(path):
            pool = torch.load(path)
        else:
            t_pool = time.time()
            pool = generated_edit_pool(backbone, lat, ext, embs, data, tc["own_pool"], DDPMSchedule(),
                                       cfg["sampling"]["lcm_guidance"], with_b)
            torch.save(pool, path)
            print("[%s] generated edit pool: %d items, %.0f s" % (name, len(pool["z_T"]), time.time() - t_pool),
                  flush=True)
        # batches share a length (token by token comparison) and, with `own_batch_by_kind`, an edit kind: the
        # pair terms' floor (a quarter of the batch's mean change) would otherwise let the large changes of F
        # and S edits swamp the small ones of A edits
        by_len = {}
        for i, p in enumerate(pool["p_free"]):
            key = (p.shape[0], pool["edit"][i][1]) if tc.get("own_batch_by_kind") else p.shape[0]
            by_len.setdefault(key, []).append(i)
    probe = None
    if getattr(args, "probe_every", 0):
        from .control_probe import RunGenerator, run_probe
        probe = (RunGenerator(args.run, args.config, backbone_kind), MotionData(args.cache, "test"))
    sched = DDPMSchedule()
    abar = sched.alphas_cumprod.float()
    rng = random.Random(11 + st.step)
    torch.manual_seed(11 + st.step)
    cn.train()
    k_ch = cfg["phase"]["channels"]
    w_default = cfg["sampling"]["lcm_guidance"]
    while not st.done() and not st.out_of_time():
        st.set_lr()
        b = tc["batch"]
        idx = [len(data) + rng.randrange(n_aug) if n_aug and rng.random() < tc["aug_prob"]
               else rng.randrange(len(data)) for _ in range(b)]
        z0, tmask = lat.sample_from(mu, logvar, tmask_all, idx)
        emb = drop_text(pick_embeddings(embs, [src[i] for i in idx], rng), tc.get("text_dropout", 0.1))
        lens = torch.tensor([refs[i].shape[0] for i in idx])
        tmax = int(lens.max())
        phase = torch.zeros(b, tmax, refs[0].shape[1])
        for j, i in enumerate(idx):
            phase[j, : lens[j]] = refs[i]
        control = cn.control_embedding(phase, lens)
        noise = torch.randn_like(z0)
        if backbone_kind == "lcm":
            t = torch.randint(1, 11, (b,)) * 100 - 1
            zt = sched.add_noise(z0, noise, t)
            w = torch.full((b,), w_default)
            res = cn(zt, t.float(), emb, control, guidance=w, tmask=tmask)
            eps = backbone(zt, t.float(), emb, guidance=w, residuals=res, tmask=tmask)
            a = abar[t][:, None, None]
            x0 = (zt - (1 - a).sqrt() * eps) / a.sqrt()
            cs, co = zip(*[lcm_boundary(int(x)) for x in t])
            z_hat = torch.tensor(co)[:, None, None] * x0 + torch.tensor(cs)[:, None, None] * zt
            l_dm = masked_mse(z_hat, z0, tmask)
        else:
            t = torch.rand(b)
            zt = (1 - t)[:, None, None] * z0 + t[:, None, None] * noise
            res = cn(zt, 1000 * t, emb, control, tmask=tmask)
            v = backbone(zt, 1000 * t, emb, residuals=res, tmask=tmask)
            l_dm = masked_mse(v, noise - z0, tmask)
            z_hat = zt - t[:, None, None] * v
        # Phase consistency through the frozen decoder and extractor (eq. 11), on a sub-batch.
        l_phase, l_amp = phase_consistency(lat, ext, z_hat, phase, lens, [phase_ok[i] for i in idx], cc, k_ch, with_b)
        loss = l_dm + cc["lambda_phase"] * l_phase + cc.get("lambda_amp", 0.0) * l_amp
        l_pair = torch.zeros(())
        if n_pair:
            l_pair = paired_edit_loss(cn, backbone, backbone_kind, lat, mu, tmask_all, refs, embs, src,
                                      [pairs[rng.randrange(len(pairs))] for _ in range(n_pair)], sched, w_default,
                                      tc.get("text_dropout", 0.1), rng, tc.get("pair_lcm_timesteps"))
            loss = loss + tc.get("lambda_pair", 1.0) * l_pair
        l_ident = torch.zeros(())
        if tc.get("ident_batch", 0):
            l_ident = (identity_loss(cn, backbone, lat, ext, embs, lengths, tc["ident_batch"], sched, w_default,
                                     with_b, rng) if backbone_kind == "lcm" else
                       identity_loss_flow(cn, backbone, lat, ext, embs, lengths, tc["ident_batch"], with_b, rng,
                                          cfg["sampling"]["flow_steps"], cfg["sampling"]["flow_guidance"]))
            loss = loss + tc.get("lambda_ident", 1.0) * l_ident
        l_own_id, l_own_pair, l_own_feat = torch.zeros(()), torch.zeros(()), torch.zeros(())
        if pool is not None:
            bucket = by_len[rng.choice(sorted(by_len))]
            ids = [bucket[rng.randrange(len(bucket))] for _ in range(tc.get("own_batch", 8))]
            l_own_id, l_own_pair, l_own_feat = own_edit_loss(cn, backbone, pool, ids, sched, w_default,
                                                             lat=lat if tc.get("lambda_own_feat", 0) else None)
            loss = (loss + tc.get("lambda_own_ident", 1.0) * l_own_id + tc.get("lambda_own_pair", 1.0) * l_own_pair +
                    tc.get("lambda_own_feat", 0.0) * l_own_feat)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(cn.parameters(), 1.0)
        opt.step()
        st.tick({"loss": loss.item(), "dm": l_dm.item(), "phase": l_phase.item(), "amp": l_amp.item(),
                 "pair": l_pair.item(), "ident": l_ident.item(), "own_id": l_own_id.item(),
                 "own_pair": l_own_pair.item(), "own_feat": l_own_feat.item()}, every=25)
        if probe and st.step % args.probe_every == 0:
            cn.eval()
            probe[0].cn = cn
            res = run_probe(probe[0], probe[1], n_clips=6, log=None)
            with open(os.path.join(args.run, name + ".probe.jsonl"), "a") as f:
                f.write(json.dumps({"step": st.step, **res}) + "\n")
            print("[%s] probe %s" % (name, {k: round(v["amp"] if ".A" in k else v["freq"], 2)
                                            for k, v in res["commands"].items()}), flush=True)
            cn.train()
    st.save(final=st.done())


def phase_consistency(lat, ext, z_hat, phase, lens, phase_ok, cc, k_ch, with_b):
    """(L_phase, L_amp) on the first cc["phase_batch"] items, every cc["phase_frame_stride"]-th frame: decode
    z_hat with the frozen VAE, extract its phase with the frozen extractor, and compare with the commanded
    manifold on a random half of the parts (at least one per item); items with phase_ok False (F edits) are
    left out. L_phase = L1 on the manifold (A cos, A sin); L_amp = L1 on A alone (the manifold L1 says little
    about A while the generated timing is still off). Both zero when neither weight is set."""
    sb = min(cc["phase_batch"], z_hat.shape[0])
    if sb == 0 or (cc["lambda_phase"] <= 0 and cc.get("lambda_amp", 0.0) <= 0):
        return torch.zeros(()), torch.zeros(())
    stride = cc["phase_frame_stride"]
    sub_len = lens[:sb]
    tm = int(sub_len.max())
    mask = torch.arange(tm)[None] < sub_len[:, None]
    x_hat = lat.decode(z_hat[:sb, : lat.vae.tokens_for(tm)], tm, mask)
    p_par = ext.extract(x_hat, frame_stride=stride)
    p_hat = manifold(p_par, with_b)  # [sb, T', D]
    p_ref = phase[:sb, :tm][:, ::stride]
    fmask = mask[:, ::stride].to(p_hat.dtype)[..., None]
    part_keep = (torch.rand(sb, len(PARTS)) < 0.5)
    part_keep[torch.arange(sb), torch.randint(0, len(PARTS), (sb,))] = True
    dmask = part_keep.repeat_interleave(2 * k_ch, dim=1).to(p_hat.dtype)
    if with_b:
        dmask = torch.cat([dmask, part_keep.repeat_interleave(k_ch, dim=1).to(p_hat.dtype)], dim=1)
    m = fmask * dmask[:, None, :] * torch.tensor([float(ok) for ok in phase_ok[:sb]])[:, None, None]
    l_phase = (m * (p_hat - p_ref).abs()).sum() / m.sum().clamp(min=1.0)
    n_m = len(PARTS) * k_ch * 2
    a_ref = p_ref[..., :n_m].reshape(*p_ref.shape[:2], len(PARTS), k_ch, 2).norm(dim=-1)
    am = m[..., :n_m].reshape(*m.shape[:2], len(PARTS), k_ch, 2)[..., 0]
    l_amp = (am * (p_par["A"] - a_ref).abs()).sum() / am.sum().clamp(min=1.0)
    return l_phase, l_amp


def lcm_clean(z_t, eps, sched, t_id):
    """The LCM student's clean latent at one time step t_id (the boundary-conditioned x0 of lcm_sample)."""
    a = sched.alphas_cumprod.float()[t_id]
    c_skip, c_out = lcm_boundary(t_id)
    return c_out * (z_t - (1 - a).sqrt() * eps) / a.sqrt() + c_skip * z_t


def identity_loss(cn, backbone, lat, ext, embs, lengths, k, sched, w, with_b, rng, t_id=799):
    """Identity control must reproduce the uncontrolled motion (issue 10: a user extracts a generated motion's
    phase, edits it and regenerates; with no edit, the controlled motion must be the one they had). For k captions
    and one clip length, from one noise z_T at the library's 1-step LCM time: z_free = the frozen backbone's
    prediction without control, p = the frozen extractor's phase of its decoded motion, and the ControlNet with
    p must predict z_free again (MSE on the normalised latent). Together with the paired loss (edited minus
    original prediction = latent change of the edit) the edit is then made relative to the user's motion."""
    n_frames = lengths[rng.randrange(len(lengths))]
    ids = [rng.randrange(len(embs)) for _ in range(k)]
    emb = pick_embeddings(embs, ids, rng)
    n = lat.vae.tokens_for(n_frames)
    z_t = torch.randn(k, n, lat.mean.shape[-1])
    t = torch.full((k,), float(t_id))
    wv = torch.full((k,), w)
    clean = lambda eps: lcm_clean(z_t, eps, sched, t_id)
    with torch.no_grad():
        z_free = clean(backbone(z_t, t, emb, guidance=wv))
        phase = manifold(ext.extract(lat.decode(z_free, n_frames)), with_b)
    control = cn.control_embedding(phase, torch.full((k,), n_frames))
    z_ctrl = clean(backbone(z_t, t, emb, guidance=wv, residuals=cn(z_t, t, emb, control, guidance=wv)))
    return ((z_ctrl - z_free) ** 2).mean()


POOL_LENGTHS = (48, 64, 80, 100, 120, 160, 196)  # frames; a batch of the pool shares one length


def generated_edit_pool(backbone, lat, ext, embs, data, n_items, sched, w, with_b, lengths=POOL_LENGTHS, seed=0,
                        t_id=799, log=print):
    """Edit targets on the backbone's OWN motions (the user's workflow: generate, extract, edit, regenerate).
    Per item: a caption and length of a training clip, a noise z_T, the 1-step LCM motion z_free without control,
    its decoded features' phase (the extractor, as the library extracts it) edited parametrically as the library
    edits it (A x s, F x s <= 1, S + d), and the target: z_free plus the latent change that the edit makes in
    joint space (augment.edit_clip on the decoded motion, VAE-encoded, minus the encoding of the unedited
    round trip, so that the encoder's own error cancels). Returns a dict of lists, one entry per item."""
    from .augment import JointClip, PART_GROUPS, edit_clip, random_edit
    from .control_metrics import phase_advance_hz
    from .phase import apply_edits
    skel = load_skeleton()
    rng = random.Random(seed)
    g = torch.Generator().manual_seed(seed)
    out = {k: [] for k in ("z_T", "emb", "z_free", "p_free", "p_edit", "delta", "f_delta", "edit")}
    tries = 0
    while len(out["z_T"]) < n_items and tries < 4 * n_items:
        tries += 1
        c = rng.randrange(len(embs))
        n_frames = rng.choice(lengths)
        emb = embs[c][rng.randrange(embs[c].shape[0])][None]
        n = lat.vae.tokens_for(n_frames)
        z_t = torch.randn(1, n, lat.mean.shape[-1], generator=g)
        with torch.no_grad():
            z_free = lcm_clean(z_t, backbone(z_t, torch.tensor([float(t_id)]), emb, guidance=torch.tensor([w])),
                               sched, t_id)
            feats = lat.decode(z_free, n_frames)
            params = {k: v[0] for k, v in ext.extract(feats).items()}
        group, kind, value = random_edit(rng)
        if kind == "F" and value > 1:
            value = 1 / value  # a speed-up shortens the clip; only slow-downs keep T rows
        rate = None
        if kind == "S":
            rate = float(np.mean([phase_advance_hz(params["A"][:, PARTS.index(p)].numpy(),
                                                   params["S"][:, PARTS.index(p)].numpy(), skel.fps)
                                  for p in PART_GROUPS[group]]))
            if rate < 0.2:
                continue
        raw = feats[0].numpy() * data.std + data.mean
        clip = JointClip(raw, skel)
        edited, span = edit_clip(clip, group, kind, value, rate, keep_length=True)
        same, _ = edit_clip(clip, group, "A", 1.0)
        if edited is None or span != (0, n_frames) or not np.isfinite(edited).all():
            continue
        norm = lambda f: torch.from_numpy(((f - data.mean) / data.std).astype(np.float32))
        with torch.no_grad():
            mu, _, _ = encode_all(lat.vae, [norm(edited), norm(same)])
        delta = (mu[0, :n] - mu[1, :n]) / lat.std[:n]
        # the same change in normalised features, for the loss through the decoder (no encoder in the way)
        f_delta = norm(edited) - norm(same)
        e = {"part": group, "kind": kind, "value": value, "channel": None, "start": None, "end": None, "blend": 0}
        out["z_T"].append(z_t[0]); out["emb"].append(emb[0]); out["z_free"].append(z_free[0])
        out["p_free"].append(manifold(params, with_b).float()); out["delta"].append(delta)
        out["f_delta"].append(f_delta)
        out["p_edit"].append(manifold(apply_edits(params, [e], with_b), with_b).float())
        out["edit"].append((group, kind, value))
        if log and len(out["z_T"]) % 250 == 0:
            log("[generated pool] %d / %d" % (len(out["z_T"]), n_items))
    return out


def own_edit_loss(cn, backbone, pool, ids, sched, w, t_id=799, lat=None):
    """On pool items (generated_edit_pool, same length within the batch): (identity, pair, feature pair) losses
    at the 1-step LCM time. identity = MSE(controlled prediction with the motion's own phase, z_free); pair = as
    paired_edit_loss, |d_pred - delta|^2 / |delta|^2 (floored at a quarter of the batch mean), d_pred = the
    prediction with the edited phase minus that with the own phase, from the same z_T. feature pair (when `lat`
    is given): the same relative error after the frozen VAE decoder, decode(edited) - decode(own) against the
    joint-space edit's change of the normalised features (f_delta). The latent target `delta` comes through the
    VAE encoder, which maps an amplitude-edited motion close to the unedited one (docs/control_training.md,
    finding 8); through the decoder the ControlNet may reach any latent that decodes to the edited motion."""
    k = len(ids)
    st = lambda key: torch.stack([pool[key][i] for i in ids])
    z_t, emb, z_free, delta = st("z_T"), st("emb"), st("z_free"), st("delta")
    phase = torch.cat([st("p_edit"), st("p_free")])
    n_frames = phase.shape[1]
    z2, e2 = z_t.repeat(2, 1, 1), emb.repeat(2, 1)
    t = torch.full((2 * k,), float(t_id))
    wv = torch.full((2 * k,), w)
    control = cn.control_embedding(phase, torch.full((2 * k,), n_frames))
    z_hat = lcm_clean(z2, backbone(z2, t, e2, guidance=wv, residuals=cn(z2, t, e2, control, guidance=wv)),
                      sched, t_id)
    l_id = ((z_hat[k:] - z_free) ** 2).mean()
    d_pred = z_hat[:k] - z_hat[k:]
    l_pair = relative_change_error(d_pred, delta)
    if lat is None:
        return l_id, l_pair, torch.zeros(())
    if "f_delta" not in pool:
        raise ValueError("the generated edit pool has no feature changes (f_delta): it was made before "
                         "lambda_own_feat existed; delete RUN/generated_pool_lcm.pt to rebuild it")
    x = lat.decode(z_hat, n_frames)
    return l_id, l_pair, relative_change_error(x[:k] - x[k:], st("f_delta"))


def relative_change_error(pred, target, mask=None):
    """Mean over the batch of |pred - target|^2 / |target|^2 per item (sums over the last two axes, `mask`
    weighting them), the denominator floored at a quarter of the batch mean so that a small change does not
    dominate. 1 for a prediction that does not change at all."""
    m = 1.0 if mask is None else mask
    err = (m * (pred - target) ** 2).sum((1, 2))
    size = (m * target ** 2).sum((1, 2))
    return (err / torch.maximum(size, 0.25 * size.mean()).clamp(min=1e-8)).mean()


def identity_loss_flow(cn, backbone, lat, ext, embs, lengths, k, with_b, rng, steps, guidance):
    """identity_loss for the flow backbone: z_free sampled without control as the library samples (Euler,
    CFG), p its decoded motion's phase; at a random point of the straight path from z_T to z_free, the
    controlled velocity with p must equal the uncontrolled one (half of the items unconditional, as CFG
    evaluates both), so that the controlled trajectory with the motion's own phase is the uncontrolled one."""
    from .schedule import flow_sample
    n_frames = lengths[rng.randrange(len(lengths))]
    emb = pick_embeddings(embs, [rng.randrange(len(embs)) for _ in range(k)], rng)
    n = lat.vae.tokens_for(n_frames)
    z_1 = torch.randn(k, n, lat.mean.shape[-1])
    with torch.no_grad():
        zero = torch.zeros_like(emb)
        z_free = flow_sample(lambda zz, t, c: backbone(zz, torch.full((k,), 1000.0 * t), emb if c else zero),
                             z_1, steps, guidance)
        phase = manifold(ext.extract(lat.decode(z_free, n_frames)), with_b)
        t = torch.rand(k)
        z_t = (1 - t)[:, None, None] * z_free + t[:, None, None] * z_1
        cond = emb * (torch.arange(k) % 2 == 0).to(emb.dtype)[:, None]
        v_free = backbone(z_t, 1000 * t, cond)
    control = cn.control_embedding(phase, torch.full((k,), n_frames))
    v_ctrl = backbone(z_t, 1000 * t, cond, residuals=cn(z_t, 1000 * t, cond, control))
    return ((v_ctrl - v_free) ** 2).mean()


def paired_edit_loss(cn, backbone, kind, lat, mu, tmask_all, refs, embs, src, pairs, sched, w_default, p_drop, rng,
                     lcm_timesteps=None):
    """Mean over a batch of (edited, original) pool indices of |dx0 - (z_e - z_o)|^2 / |z_e - z_o|^2, where dx0 is
    the difference of the clean-latent predictions for the SAME noisy input z_t (made from the original's
    posterior mean) with the edited and with the original phase, same time and caption. 1 when the prediction
    ignores the phase. The noisy input must be shared: with a shared noise instead, z_t itself carries
    sqrt(abar) (z_e - z_o) and a phase-blind denoiser satisfies the loss exactly.
    Per pair (each edit counts alike), the denominator floored at a quarter of the batch mean so that a small
    edit does not dominate. lcm_timesteps: the LCM time steps to draw from (default every boundary 99..999;
    the library's 1-step LCM samples at 799 only, so that step is where following an edit matters)."""
    p = len(pairs)
    idx_e, idx_o = [e for e, _ in pairs], [o for _, o in pairs]
    tmask = tmask_all[idx_o]
    n = int(tmask.sum(1).max())
    tmask = tmask[:, :n]
    norm = lambda ids: (mu[ids][:, :n] - lat.mean[:n]) / lat.std[:n] * tmask[..., None].to(mu.dtype)
    z_e, z_o = norm(idx_e), norm(idx_o)
    emb = drop_text(pick_embeddings(embs, [src[o] for o in idx_o], rng), p_drop).repeat(2, 1)
    lens = torch.tensor([refs[i].shape[0] for i in idx_e + idx_o])
    phase = torch.zeros(2 * p, int(lens.max()), refs[0].shape[1])
    for j, i in enumerate(idx_e + idx_o):
        phase[j, : lens[j]] = refs[i]
    control = cn.control_embedding(phase, lens)
    noise = torch.randn_like(z_o)
    tm2 = tmask.repeat(2, 1)
    if kind == "lcm":
        t = (torch.tensor([lcm_timesteps[rng.randrange(len(lcm_timesteps))] for _ in range(p)]) if lcm_timesteps
             else torch.randint(1, 11, (p,)) * 100 - 1)
        zt = sched.add_noise(z_o, noise, t).repeat(2, 1, 1)
        t2 = t.repeat(2).float()
        w = torch.full((2 * p,), w_default)
        eps = backbone(zt, t2, emb, guidance=w, residuals=cn(zt, t2, emb, control, guidance=w, tmask=tm2), tmask=tm2)
        a = sched.alphas_cumprod.float()[t][:, None, None]
        d_x0 = -((1 - a) / a).sqrt() * (eps[:p] - eps[p:])
    else:
        t = torch.rand(p)
        zt = ((1 - t)[:, None, None] * z_o + t[:, None, None] * noise).repeat(2, 1, 1)
        v = backbone(zt, 1000 * t.repeat(2), emb, residuals=cn(zt, 1000 * t.repeat(2), emb, control, tmask=tm2),
                     tmask=tm2)
        d_x0 = -t[:, None, None] * (v[:p] - v[p:])
    m = tmask[..., None].to(d_x0.dtype)
    d_true = z_e - z_o
    return relative_change_error(d_x0, d_true, m)


STAGES = {"augment": augmented_raw, "vae": stage_vae, "vae-decoder": stage_vae_decoder,
          "vae-augmented": lambda a, c: stage_vae_decoder(a, c, whole=True), "pae": stage_pae, "text": stage_text, "denoiser": stage_denoiser, "lcm": stage_lcm, "flow": stage_flow,
          "control-lcm": lambda a, c: stage_control(a, c, "lcm"), "control-flow": lambda a, c: stage_control(a, c, "flow")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stage", choices=sorted(STAGES))
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--run", default="runs/shipped")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--max-minutes", type=float, default=None)
    ap.add_argument("--steps", type=int, default=None, help="override the config's step count")
    ap.add_argument("--init", default=None, help="vae-decoder: the VAE to start from (default RUN/vae.pt); control stages: start from this ControlNet (a run's "
                    "control-*.pt or an exported controlnet_*.npz; fine-tuning) when the run has none of its own")
    ap.add_argument("--probe-every", type=int, default=0, help="control stages: run bpc_ref.control_probe "
                    "every N steps (log RUN/control-*.probe.jsonl)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if not os.path.isdir(args.cache):
        sys.exit("no dataset cache at %s: run `python -m bpc_ref.dataset build` first" % args.cache)
    os.makedirs(args.run, exist_ok=True)
    cfg = json.load(open(args.config))
    if args.steps is not None:
        key = {"control-lcm": "control", "control-flow": "control"}.get(args.stage, args.stage)
        cfg["train"][key]["steps"] = args.steps
    STAGES[args.stage](args, cfg)


if __name__ == "__main__":
    main()
