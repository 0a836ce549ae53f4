#!/usr/bin/env python3
"""Export LSeg's image encoder (demo_e200.ckpt) into the vln-ros visual-encoder contract.

    image    f32 [1,3,H,W]   RGB, x/255 then (x - 0.5) / 0.5 (the Rust encoder does this)
    features f32 [1,512,h,w] per-pixel visual-language features, L2-normalised over the 512 channels

The exported graph is LSeg's image path only (ViT-L/16 + DPT head up to `scratch.head1`, then the
normalisation of `LSegNet.forward`); the text side is the separate CLIP ViT-B/32 text tower
(export_clip_text.py), which LSeg keeps frozen, so the two share one embedding space.

Requirements (not needed by vln-ros itself; use a separate venv):
    git clone https://github.com/isl-org/lang-seg && cd lang-seg
    pip install torch torchvision pytorch-lightning==1.3.5 timm==0.5.4 \
        git+https://github.com/openai/CLIP.git onnx onnxruntime numpy
Checkpoint: demo_e200.ckpt, linked from the lang-seg README ("Download the demo model"); VLMaps'
README links the same file. Then, from the lang-seg folder:
    python /path/to/vln-ros/models/export_lseg.py --checkpoint demo_e200.ckpt \
        --out /path/to/vln-ros/models/lseg_vit_l16_480.onnx

The input size is fixed at export (default 480 x 480, LSeg's crop size; --height/--width must be
multiples of 32). The Rust encoder letterboxes each camera frame into it, or runs VLMaps' sliding
windows (`visual_encoder.preprocess` in config/vln_mapper.yaml).

    python models/export_lseg.py --random-weights --out /tmp/lseg_random.onnx   # no lang-seg, no download

--random-weights builds LSeg's image path in lang-seg's layout from registry packages only (timm's
ViT-L/16 with hooks after blocks 5, 11, 17, 23, the "project" readout, DPT's reassemble convolutions,
four RefineNet fusion blocks with batch norm, the 1x1 head to 512 channels at H/2) with random
weights, and runs the same wrapper, export and check: it proves this script and the Rust loader on a
graph of the real size and cost (requirements: pip install torch timm onnx onnxruntime numpy).
"""

import argparse
import sys

import numpy as np


def load_lseg(checkpoint):
    # LSeg's own module, as its demo notebook loads it.
    from modules.lseg_module import LSegModule

    module = LSegModule.load_from_checkpoint(
        checkpoint_path=checkpoint,
        data_path="../datasets/",
        dataset="ade20k",
        backbone="clip_vitl16_384",
        aux=False,
        num_features=256,
        aux_weight=0,
        se_loss=False,
        se_weight=0,
        base_lr=0,
        batch_size=1,
        max_epochs=0,
        ignore_index=255,
        dropout=0.0,
        scale_inv=False,
        augment=False,
        no_batchnorm=False,
        widehead=True,
        widehead_hr=False,
        map_location="cpu",
        arch_option=0,
        block_depth=0,
        activation="lrelu",
    )
    net = module.net if hasattr(module, "net") else module
    return net.float().eval()


def lang_seg_forward_vit():
    try:
        from modules.models.lseg_blocks import forward_vit
    except ImportError:
        from modules.models.lseg_vit import forward_vit
    return forward_vit


# lang-seg's clip_vitl16_384 layout: hooks, reassemble widths, fusion width, output channels.
VIT_HOOKS = (5, 11, 17, 23)
REASSEMBLE = (256, 512, 1024, 1024)
FUSION = 256
OUT_C = 512


def build_random_lseg(height, width):
    """LSegNet's image path with random weights, under lang-seg's module names."""
    import timm
    import torch
    from torch import nn

    class Residual(nn.Module):
        # ResidualConvUnit_custom with bn=True (LSegNet sets use_bn).
        def __init__(self, c):
            super().__init__()
            self.conv1 = nn.Conv2d(c, c, 3, padding=1, bias=False)
            self.bn1 = nn.BatchNorm2d(c)
            self.conv2 = nn.Conv2d(c, c, 3, padding=1, bias=False)
            self.bn2 = nn.BatchNorm2d(c)
            self.activation = nn.ReLU(False)

        def forward(self, x):
            out = self.bn1(self.conv1(self.activation(x)))
            out = self.bn2(self.conv2(self.activation(out)))
            return out + x

    class Fusion(nn.Module):
        # FeatureFusionBlock_custom: add the skip, refine, upsample 2x (align_corners), 1x1 out.
        def __init__(self, c):
            super().__init__()
            self.resConfUnit1 = Residual(c)
            self.resConfUnit2 = Residual(c)
            self.out_conv = nn.Conv2d(c, c, 1)

        def forward(self, *xs):
            out = xs[0]
            if len(xs) == 2:
                out = out + self.resConfUnit1(xs[1])
            out = self.resConfUnit2(out)
            out = nn.functional.interpolate(out, scale_factor=2, mode="bilinear", align_corners=True)
            return self.out_conv(out)

    class Readout(nn.Module):
        # ProjectReadout: each patch token concatenated with the class token, Linear + GELU.
        def __init__(self, dim):
            super().__init__()
            self.project = nn.Sequential(nn.Linear(2 * dim, dim), nn.GELU())

        def forward(self, tokens, cls):
            return self.project(torch.cat([tokens, cls.expand_as(tokens)], dim=-1))

    dim = 1024
    pretrained = nn.Module()
    pretrained.model = timm.create_model(
        "vit_large_patch16_384", pretrained=False, img_size=(height, width), num_classes=0)
    pretrained.readout = nn.ModuleList(Readout(dim) for _ in VIT_HOOKS)
    c1, c2, c3, c4 = REASSEMBLE
    pretrained.act_postprocess1 = nn.Sequential(nn.Conv2d(dim, c1, 1), nn.ConvTranspose2d(c1, c1, 4, stride=4))
    pretrained.act_postprocess2 = nn.Sequential(nn.Conv2d(dim, c2, 1), nn.ConvTranspose2d(c2, c2, 2, stride=2))
    pretrained.act_postprocess3 = nn.Sequential(nn.Conv2d(dim, c3, 1))
    pretrained.act_postprocess4 = nn.Sequential(nn.Conv2d(dim, c4, 1), nn.Conv2d(c4, c4, 3, stride=2, padding=1))

    scratch = nn.Module()
    for i, c in enumerate(REASSEMBLE, start=1):
        setattr(scratch, f"layer{i}_rn", nn.Conv2d(c, FUSION, 3, padding=1, bias=False))
        setattr(scratch, f"refinenet{i}", Fusion(FUSION))
    scratch.head1 = nn.Conv2d(FUSION, OUT_C, 1)

    net = nn.Module()
    net.pretrained, net.scratch = pretrained, scratch
    return net.float().eval()


def timm_forward_vit(pretrained, image):
    """forward_vit for build_random_lseg: the four hooked token maps, reassembled to 1/4..1/32."""
    _, _, h, w = image.shape
    hooked = pretrained.model.forward_intermediates(
        image, indices=list(VIT_HOOKS), return_prefix_tokens=True, norm=False, output_fmt="NLC",
        intermediates_only=True)
    layers = []
    for (tokens, prefix), readout, post in zip(
            hooked, pretrained.readout,
            (pretrained.act_postprocess1, pretrained.act_postprocess2, pretrained.act_postprocess3,
             pretrained.act_postprocess4)):
        x = readout(tokens, prefix[:, :1])
        x = x.transpose(1, 2).reshape(x.shape[0], x.shape[2], h // 16, w // 16)
        layers.append(post(x))
    return layers


def make_wrapper(net, forward_vit):
    import torch

    class ImageEncoder(torch.nn.Module):
        """LSegNet.forward's image path, returning the normalised per-pixel features."""

        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, image):
            net = self.net
            layer_1, layer_2, layer_3, layer_4 = forward_vit(net.pretrained, image)
            layer_1_rn = net.scratch.layer1_rn(layer_1)
            layer_2_rn = net.scratch.layer2_rn(layer_2)
            layer_3_rn = net.scratch.layer3_rn(layer_3)
            layer_4_rn = net.scratch.layer4_rn(layer_4)
            path_4 = net.scratch.refinenet4(layer_4_rn)
            path_3 = net.scratch.refinenet3(path_4, layer_3_rn)
            path_2 = net.scratch.refinenet2(path_3, layer_2_rn)
            path_1 = net.scratch.refinenet1(path_2, layer_1_rn)
            features = net.scratch.head1(path_1)
            norm = features.norm(dim=1, keepdim=True).clamp_min(1e-12)
            return features / norm

    return ImageEncoder(net).eval()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="demo_e200.ckpt")
    source.add_argument("--random-weights", action="store_true", help="lang-seg's layout from timm, random weights")
    parser.add_argument("--out", default="lseg_vit_l16_480.onnx")
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--opset", type=int, default=17)
    args = parser.parse_args()
    if args.height % 32 or args.width % 32:
        sys.exit("--height and --width must be multiples of 32")

    import onnx
    import onnxruntime as ort
    import torch

    torch.manual_seed(0)
    if args.random_weights:
        wrapper = make_wrapper(build_random_lseg(args.height, args.width), timm_forward_vit)
    else:
        wrapper = make_wrapper(load_lseg(args.checkpoint), lang_seg_forward_vit())
    params = sum(p.numel() for p in wrapper.parameters())
    print(f"LSeg image path: {params / 1e6:.1f} M parameters")
    rng = np.random.default_rng(0)
    image = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(1, 3, args.height, args.width)).astype(np.float32))
    with torch.no_grad():
        expected = wrapper(image).numpy()
        torch.onnx.export(
            wrapper, (image,), args.out, input_names=["image"], output_names=["features"],
            opset_version=args.opset, do_constant_folding=True, dynamo=False,
        )
    onnx.checker.check_model(onnx.load(args.out, load_external_data=False))

    # The exported file must meet the contract and agree with PyTorch.
    session = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    (inp,), (out,) = session.get_inputs(), session.get_outputs()
    assert inp.name == "image" and inp.shape == [1, 3, args.height, args.width], inp
    assert out.name == "features" and out.shape[:2] == [1, 512], out
    got = session.run(None, {"image": image.numpy()})[0]
    err = float(np.abs(got - expected).max())
    norms = np.linalg.norm(got[0], axis=0)
    print(f"features {got.shape}, max |onnx - torch| = {err:.2e}, per-pixel norm {norms.min():.4f}..{norms.max():.4f}")
    if err > 1e-3:
        sys.exit("ONNX Runtime and PyTorch disagree")


if __name__ == "__main__":
    main()
