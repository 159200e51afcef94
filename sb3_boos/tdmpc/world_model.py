"""TD-MPC's task-oriented latent dynamics model (TOLD): encoder h, dynamics d, reward R, twin Q and policy prior pi.

Plain torch modules, no env or buffer inside. Shapes: observations ``(N, *obs_shape)`` (uint8 images are scaled
here), latents ``(N, latent_dim)``, actions ``(N, action_dim)`` in [-1, 1].
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from sb3_boos.tdmpc.precision import compute_dtype

# (channels, kernel, stride) of TD-MPC's pixel encoder: 84 px -> 32 x 3 x 3.
REFERENCE_CNN = ((32, 7, 2), (32, 5, 2), (32, 3, 2), (32, 3, 2))
# The policy prior's noise is clipped to +-0.3 and its action kept 1e-6 inside [-1, 1] (TD-MPC v1's
# TruncatedNormal.sample(clip=0.3), whose clamp bounds are low + eps and high - eps with eps = 1e-6).
POLICY_NOISE_CLIP = 0.3
ACTION_BOUND_EPS = 1e-6


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """Linear-ELU layers of the given hidden widths, then a linear output."""
    layers, width = [], in_dim
    for size in hidden:
        layers += [nn.Linear(width, size), nn.ELU(inplace=True)]  # in place: saves an allocation per layer
        width = size
    return nn.Sequential(*layers, nn.Linear(width, out_dim))


class PairLinear(nn.Module):
    """Two independent linear layers applied as one batched matmul: ``(2, N, in)`` or a shared ``(N, in)`` ->
    ``(2, N, out)``."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(th.empty(2, in_dim, out_dim))
        self.bias = nn.Parameter(th.zeros(2, 1, out_dim))
        with th.no_grad():  # each member initialised as its own nn.Linear would be
            for i in range(2):
                self.weight[i] = nn.init.orthogonal_(th.empty(out_dim, in_dim)).T

    def forward(self, x: th.Tensor) -> th.Tensor:
        if x.dim() == 2:
            # A shared input, broadcast (not copied) to both members: the output is (2, N, out) contiguous with the
            # bias inside the GEMM, which measured faster than one GEMM against both weights side by side followed
            # by a transposed bias add (whose strided result LayerNorm then had to copy).
            x = x.expand(2, *x.shape)
        return th.baddbmm(self.bias, x, self.weight)


class PairLayerNorm(nn.Module):
    """Layer norm with separate affine parameters for each member of a pair: ``(2, N, d)``."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(th.ones(2, 1, dim))
        self.bias = nn.Parameter(th.zeros(2, 1, dim))

    def forward(self, x: th.Tensor) -> th.Tensor:
        # One fused pass for the affine map instead of a multiply and an add over (2, N, d), in the input's dtype.
        return th.addcmul(self.bias.to(x.dtype), F.layer_norm(x, x.shape[-1:]), self.weight.to(x.dtype))


class TwinQ(nn.Module):
    """Q1 and Q2, each Linear-LayerNorm-Tanh-Linear-ELU-Linear, evaluated together: ``(N, z + a) -> (2, N, 1)``."""

    def __init__(self, in_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            PairLinear(in_dim, hidden), PairLayerNorm(hidden), nn.Tanh(),
            PairLinear(hidden, hidden), nn.ELU(inplace=True), PairLinear(hidden, 1),
        )  # fmt: skip

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)


class PixelEncoder(nn.Module):
    """Convolutions with ReLU, flattened, then a linear map to the latent: uint8 ``(N, C, H, W) -> (N, latent)``."""

    def __init__(self, shape: tuple[int, ...], latent_dim: int, layers: Sequence[tuple[int, int, int]]) -> None:
        super().__init__()
        convs, channels = [], shape[0]
        for out_channels, kernel, stride in layers:
            convs.append(nn.Conv2d(channels, out_channels, kernel, stride))
            channels = out_channels
        # Channels-last convolutions run about 10% faster on the CPU (oneDNN) and use NHWC kernels on CUDA.
        self.convs = nn.ModuleList(convs).to(memory_format=th.channels_last)
        try:
            with th.no_grad():
                n_features = self.features(th.zeros(1, *shape, dtype=th.uint8)).shape[1]
        except RuntimeError as error:
            raise ValueError(
                f"The convolutions {list(layers)} leave nothing of a {shape} image; use fewer or smaller."
            ) from error
        self.out = nn.Linear(n_features, latent_dim)

    def features(self, pixels: th.Tensor) -> th.Tensor:
        """Flattened convolution features of pixels in [0, 255] (uint8, or already through :func:`prepare_pixels`)."""
        x = prepare_pixels(pixels)
        first, *rest = self.convs
        # conv(x / 255) with the 1/255 folded into the weights: the same map, without a pass over the whole input.
        x = F.relu_(F.conv2d(x, first.weight / 255.0, first.bias, first.stride))
        for conv in rest:
            x = F.relu_(conv(x))
        return x.flatten(1)

    def forward(self, pixels: th.Tensor) -> th.Tensor:
        return self.out(self.features(pixels))


def prepare_pixels(pixels: th.Tensor) -> th.Tensor:
    """Images ``(..., C, H, W)`` in [0, 255] as the convolutions read them: channels-last, in the compute dtype.

    A no-op on a tensor it returned. Preparing a whole training window once, instead of each encoder converting
    its own copy, saves a pass over every image per extra encoder.
    """
    dtype = compute_dtype(pixels.device.type)
    lead, image = pixels.shape[:-3], pixels.shape[-3:]
    x = pixels.reshape(-1, *image)
    if x.dtype == dtype and x.is_contiguous(memory_format=th.channels_last):
        return pixels
    # Lay out the uint8 bytes first, then convert once to the compute dtype: about 3x cheaper than converting and
    # permuting in one go, and no second (autocast) cast of a float copy. uint8 values are exact in bf16.
    x = x.contiguous(memory_format=th.channels_last).to(dtype)
    return x.view(*lead, *image) if lead != x.shape[:1] else x


class WorldModel(nn.Module):
    """TOLD with TD-MPC's architecture and initialisation (orthogonal; reward and Q output layers zero).

    :param observation_space: Box of pixels (uint8, channel-first) or of a state vector, or a Dict of ``pixels`` and
        ``proprio``, fused as MoDem: ``h(o, s) = fuse(pixel_encoder(o) + state_encoder(s))``
    :param action_dim: action size
    :param latent_dim: size of z
    :param mlp_dim: hidden width of dynamics, reward, policy and Q
    :param enc_dim: hidden width of the state (and proprio) encoder
    :param cnn_layers: ``(channels, kernel, stride)`` per convolution of the pixel encoder
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_dim: int,
        latent_dim: int = 50,
        mlp_dim: int = 512,
        enc_dim: int = 256,
        cnn_layers: Sequence[tuple[int, int, int]] = REFERENCE_CNN,
    ) -> None:
        super().__init__()
        self.latent_dim, self.action_dim = latent_dim, action_dim
        self.is_dict = isinstance(observation_space, spaces.Dict)
        if self.is_dict:
            self.pixel_encoder = PixelEncoder(observation_space["pixels"].shape, latent_dim, cnn_layers)
            self.state_encoder = mlp(observation_space["proprio"].shape[0], [enc_dim], latent_dim)
            self.fuse = mlp(latent_dim, [enc_dim], latent_dim)
        elif len(observation_space.shape) == 3:
            self.pixel_encoder = PixelEncoder(observation_space.shape, latent_dim, cnn_layers)
        else:
            self.state_encoder = mlp(observation_space.shape[0], [enc_dim], latent_dim)
        self.dynamics = mlp(latent_dim + action_dim, [mlp_dim, mlp_dim], latent_dim)
        self.reward = mlp(latent_dim + action_dim, [mlp_dim, mlp_dim], 1)
        self.policy = mlp(latent_dim, [mlp_dim, mlp_dim], action_dim)
        self.q = TwinQ(latent_dim + action_dim, mlp_dim)
        self.apply(_orthogonal_init)
        for last in (self.reward[-1], self.q.net[-1]):
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)

    def prepare(self, obs: th.Tensor | dict[str, th.Tensor]) -> th.Tensor | dict[str, th.Tensor]:
        """Observations of any leading shape with their images converted once for the convolutions
        (:func:`prepare_pixels`); state vectors unchanged. Call it in the precision block that encodes them."""
        if self.is_dict:
            return {**obs, "pixels": prepare_pixels(obs["pixels"])}
        return prepare_pixels(obs) if hasattr(self, "pixel_encoder") else obs

    def encode(self, obs: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        """h(o): observation batch to latents ``(N, latent_dim)``."""
        if self.is_dict:  # MoDem's fusion: the two embeddings are summed, then mapped by a small MLP
            return self.fuse(self.pixel_encoder(obs["pixels"]) + self.state_encoder(obs["proprio"].float()))
        if hasattr(self, "pixel_encoder"):
            return self.pixel_encoder(obs)
        return self.state_encoder(obs.float())

    def encoder_parameters(self) -> list[nn.Parameter]:
        """Parameters of h (pixel and state encoders and the fusion MLP)."""
        names = ("pixel_encoder", "state_encoder", "fuse")
        return [p for name in names if hasattr(self, name) for p in getattr(self, name).parameters()]

    def next(self, z: th.Tensor, a: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """d(z, a) and R(z, a): next latent ``(N, latent)`` and predicted reward ``(N, 1)``."""
        x = th.cat([z, a], dim=-1)
        # d and R read the same input: their first layers run as one GEMM (same weights, same result, ~10% faster).
        first_d, first_r = self.dynamics[0], self.reward[0]
        hidden = F.linear(x, th.cat([first_d.weight, first_r.weight]), th.cat([first_d.bias, first_r.bias]))
        hidden_d, hidden_r = F.elu(hidden).split([first_d.out_features, first_r.out_features], dim=-1)
        return self.dynamics[2:](hidden_d), self.reward[2:](hidden_r)

    def pi_mean(self, z: th.Tensor) -> th.Tensor:
        """``tanh(pi(z))``, the policy prior without noise: ``(N, action_dim)``."""
        return th.tanh(self.policy(z))

    def pi(
        self, z: th.Tensor, std: float = 0.0, generator: th.Generator | None = None, eps: th.Tensor | None = None
    ) -> th.Tensor:
        """Policy prior ``(N, action_dim)``: ``tanh(pi(z))``, plus (``std > 0``) Gaussian noise of ``std`` clipped to
        +-0.3, the sum clamped inside [-1, 1] with a straight-through gradient (TD-MPC v1's truncated normal).

        ``eps`` is the standard normal noise ``(N, action_dim)`` to use, drawn from ``generator`` when None.
        """
        mu = self.pi_mean(z)
        if std > 0:
            # Drawn in fp32 whatever the compute precision: the same generator gives the same noise in fp32 and bf16.
            if eps is None:
                eps = th.randn(mu.shape, device=mu.device, generator=generator)
            noise = (eps * std).clamp_(-POLICY_NOISE_CLIP, POLICY_NOISE_CLIP)
            return straight_through_clamp(mu + noise.to(mu.dtype))
        return mu

    def Q(self, z: th.Tensor, a: th.Tensor) -> th.Tensor:
        """Both Q heads at once: ``(2, N, 1)``."""
        return self.q(th.cat([z, a], dim=-1))

    def track_q_grad(self, enable: bool) -> None:
        """Freeze or unfreeze Q's parameters (the policy update must not move Q)."""
        for p in self.q.parameters():
            p.requires_grad_(enable)


def straight_through_clamp(x: th.Tensor) -> th.Tensor:
    """Clamp to ``[-1 + 1e-6, 1 - 1e-6]`` in the forward pass; the gradient passes as if unclamped."""
    clamped = x.clamp(-1.0 + ACTION_BOUND_EPS, 1.0 - ACTION_BOUND_EPS)
    if not x.requires_grad:
        return clamped
    return x + (clamped - x).detach()


def _orthogonal_init(module: nn.Module) -> None:
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Conv2d):  # drawn contiguous, then copied into the channels-last weight
        with th.no_grad():
            module.weight.copy_(nn.init.orthogonal_(th.empty(module.weight.shape), nn.init.calculate_gain("relu")))
        nn.init.zeros_(module.bias)
