#!/usr/bin/env python3
"""Export the CLIP ViT-B/32 text tower (LSeg's, frozen in training) into the vln-ros contract.

    token_ids  i64 [K,77]  CLIP BPE ids (start 49406, end 49407, padded with 0), K dynamic
    embeddings f32 [K,512] L2-normalised

The Rust side tokenises with the same vocabulary (models/clip/bpe_simple_vocab_16e6.txt.gz) and
checks its ids against open_clip's; this script checks the exported graph against PyTorch on a few
labels tokenised by open_clip.

Requirements (separate venv): pip install torch open_clip_torch onnx onnxruntime numpy
Weights: OpenAI's ViT-B/32, either downloaded by open_clip (`--pretrained openai`, fetched from the
Hugging Face hub on first use) or a local file: OpenAI's `ViT-B-32.pt` (the "ViT-B/32" URL in the `_MODELS` table of
openai/CLIP's clip/clip.py, under https://openaipublic.azureedge.net/clip/models/), passed as
`--pretrained /path/ViT-B-32.pt`.

    python models/export_clip_text.py --out models/clip_text_vit_b32.onnx
    python models/export_clip_text.py --random-weights --out /tmp/clip_random.onnx  # no download

--random-weights builds the same ViT-B/32 text tower (open_clip, no pretrained tag) with random
weights and runs the whole export and check: it proves the script and the Rust loader on the real
graph, and times it (the cost does not depend on the weights).
"""

import argparse
import sys

import numpy as np

CONTEXT_LENGTH = 77


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--pretrained", default="openai", help="open_clip tag or a local ViT-B-32.pt")
    source.add_argument("--random-weights", action="store_true", help="same tower, random weights")
    parser.add_argument("--out", default="clip_text_vit_b32.onnx")
    parser.add_argument("--opset", type=int, default=17)
    args = parser.parse_args()

    import onnx
    import onnxruntime as ort
    import open_clip
    import torch

    pretrained = None if args.random_weights else args.pretrained
    model, _, _ = open_clip.create_model_and_transforms("ViT-B-32", pretrained=pretrained)
    model = model.float().eval()
    tokenizer = open_clip.get_tokenizer("ViT-B-32")

    class TextTower(torch.nn.Module):
        def __init__(self, clip_model):
            super().__init__()
            self.clip_model = clip_model

        def forward(self, token_ids):
            embeddings = self.clip_model.encode_text(token_ids)
            return embeddings / embeddings.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    tower = TextTower(model).eval()
    labels = ["chair", "green chair", "kitchen counter", "other"]
    ids = tokenizer(labels).to(torch.int64)
    assert ids.shape == (len(labels), CONTEXT_LENGTH)
    with torch.no_grad():
        expected = tower(ids).numpy()
        torch.onnx.export(
            tower, (ids,), args.out, input_names=["token_ids"], output_names=["embeddings"],
            dynamic_axes={"token_ids": {0: "num_texts"}, "embeddings": {0: "num_texts"}},
            opset_version=args.opset, do_constant_folding=True, dynamo=False,
        )
    onnx.checker.check_model(onnx.load(args.out))

    session = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    (inp,), (out,) = session.get_inputs(), session.get_outputs()
    assert inp.name == "token_ids" and inp.shape[1] == CONTEXT_LENGTH, inp
    assert out.name == "embeddings" and out.shape[1] == 512, out
    # a batch size different from the traced one, to check the dynamic axis
    got = session.run(None, {"token_ids": ids.numpy()[:3]})[0]
    err = float(np.abs(got - expected[:3]).max())
    sims = got @ got.T
    print(f"embeddings {got.shape}, max |onnx - torch| = {err:.2e}")
    print("cosine(green chair, chair) = %.3f, cosine(green chair, kitchen counter) = %.3f" % (sims[1, 0], sims[1, 2]))
    if err > 1e-4:
        sys.exit("ONNX Runtime and PyTorch disagree")


if __name__ == "__main__":
    main()
