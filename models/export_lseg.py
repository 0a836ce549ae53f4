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
multiples of 32). The Rust encoder resizes each camera frame to it.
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


def make_wrapper(net):
    import torch

    try:
        from modules.models.lseg_blocks import forward_vit
    except ImportError:
        from modules.models.lseg_vit import forward_vit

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
    parser.add_argument("--checkpoint", required=True, help="demo_e200.ckpt")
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

    wrapper = make_wrapper(load_lseg(args.checkpoint))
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
