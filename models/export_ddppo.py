#!/usr/bin/env python3
"""Export a habitat-baselines DD-PPO PointNav policy (e.g. gibson-2plus-resnet50.pth) into the
vln-ros point-goal policy contract.

    depth            f32 [1,256,256,1]  metres clipped to 0..10 and divided by 10 (the Rust wrapper)
    pointgoal        f32 [1,2]          (rho m, phi rad), phi > 0 = goal to the LEFT (habitat's
                                        pointgoal_with_gps_compass); the network turns it into
                                        [rho, cos(-phi), sin(-phi)] inside the graph
    hidden_state     f32 [1,4,512]      h and c of the 2-layer LSTM, batch first
    prev_action      i64 [1,1]          the action executed before (0 on the first step)
    mask             f32 [1,1]          0 on an episode's first step, else 1
    -> logits        f32 [1,4]          0 stop, 1 forward 0.25 m, 2 left, 3 right (trained: 10 deg)
    -> hidden_state_out f32 [1,4,512]

Checkpoints: habitat-lab's DD-PPO release, https://dl.fbaipublicfiles.com/habitat/data/baselines/v1/ddppo/ddppo-models.zip
(the habitat-lab README's "DD-PPO" section links it; it holds gibson-2plus-resnet50.pth, the depth
policy VLFM and others use, and more). The architecture: ResNet-50 with GroupNorm (32 base planes) on
depth, a 2-layer LSTM of 512, goal and previous-action embeddings.

Requirements (separate venv; habitat-sim is NOT needed): pip install torch gym==0.23 onnx onnxruntime
numpy and habitat-lab + habitat-baselines (tested against the 0.2.x / 0.3.x API of
`habitat_baselines.rl.ddppo.policy.resnet_policy.PointNavResNetPolicy`):
    git clone https://github.com/facebookresearch/habitat-lab && pip install -e habitat-lab/habitat-lab -e habitat-lab/habitat-baselines

    python models/export_ddppo.py --checkpoint gibson-2plus-resnet50.pth --out models/ddppo_gibson_resnet50.onnx
    python models/export_ddppo.py --random-weights --out /tmp/ddppo_random.onnx   # same architecture, no download

--random-weights builds the same network with random weights and runs the whole export and check:
use it to test this script where the checkpoint cannot be downloaded.
"""

import argparse
import sys

import numpy as np

GOAL_UUID = "pointgoal_with_gps_compass"


def build_policy(hidden_size, layers, backbone, baseplanes, height, width):
    from gym import spaces

    from habitat_baselines.rl.ddppo.policy.resnet_policy import PointNavResNetPolicy

    observation_space = spaces.Dict({
        "depth": spaces.Box(low=0.0, high=1.0, shape=(height, width, 1), dtype=np.float32),
        GOAL_UUID: spaces.Box(low=np.finfo(np.float32).min, high=np.finfo(np.float32).max, shape=(2,),
                              dtype=np.float32),
    })
    action_space = spaces.Discrete(4)
    return PointNavResNetPolicy(
        observation_space=observation_space,
        action_space=action_space,
        hidden_size=hidden_size,
        num_recurrent_layers=layers,
        rnn_type="LSTM",
        resnet_baseplanes=baseplanes,
        backbone=backbone,
        normalize_visual_inputs=False,  # depth-only policy: no RGB normalisation
    )


def load_weights(policy, checkpoint):
    import torch

    ckpt = torch.load(checkpoint, map_location="cpu", weights_only=False)
    state = ckpt.get("state_dict", ckpt)
    # The trainer saves the actor-critic under "actor_critic."
    state = {k[len("actor_critic."):] if k.startswith("actor_critic.") else k: v for k, v in state.items()}
    missing, unexpected = policy.load_state_dict(state, strict=False)
    # The critic is not exported; anything else missing means a wrong architecture.
    missing = [k for k in missing if not k.startswith("critic.")]
    if missing:
        sys.exit(f"checkpoint does not fit the network: missing {missing[:8]}...")
    if unexpected:
        print(f"ignored {len(unexpected)} checkpoint entries, e.g. {unexpected[:4]}", file=sys.stderr)


def make_wrapper(policy, layers_first):
    import torch

    class ContractPolicy(torch.nn.Module):
        """The contract's inputs -> (logits, new hidden state), one step, batch 1."""

        def __init__(self, policy):
            super().__init__()
            self.net = policy.net
            self.linear = policy.action_distribution.linear

        def forward(self, depth, pointgoal, hidden_state, prev_action, mask):
            observations = {"depth": depth, GOAL_UUID: pointgoal}
            masks = mask > 0.5  # habitat-baselines >= 0.2 takes bool masks
            states = hidden_state.transpose(0, 1) if layers_first else hidden_state
            out = self.net(observations, states, prev_action, masks)
            features, new_states = out[0], out[1]
            if layers_first:
                new_states = new_states.transpose(0, 1)
            return self.linear(features), new_states

    return ContractPolicy(policy).eval()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="habitat-baselines .pth, e.g. gibson-2plus-resnet50.pth")
    source.add_argument("--random-weights", action="store_true", help="same network, random weights")
    parser.add_argument("--out", default="ddppo_gibson_resnet50.onnx")
    parser.add_argument("--backbone", default="resnet50")
    parser.add_argument("--baseplanes", type=int, default=32)
    parser.add_argument("--hidden-size", type=int, default=512)
    parser.add_argument("--lstm-layers", type=int, default=2)
    parser.add_argument("--size", type=int, default=256, help="depth input height = width")
    parser.add_argument("--layers-first", action="store_true",
                        help="the installed habitat-baselines keeps hidden states as [L,N,D] (old versions)")
    parser.add_argument("--opset", type=int, default=17)
    args = parser.parse_args()

    import onnx
    import onnxruntime as ort
    import torch

    torch.manual_seed(0)
    policy = build_policy(args.hidden_size, args.lstm_layers, args.backbone, args.baseplanes, args.size, args.size)
    if args.checkpoint:
        load_weights(policy, args.checkpoint)
    policy.eval()
    wrapper = make_wrapper(policy, args.layers_first)
    state_layers = policy.net.num_recurrent_layers  # 2 * LSTM layers (h and c)

    rng = np.random.default_rng(0)

    def inputs(mask):
        return (
            torch.from_numpy(rng.uniform(0, 1, size=(1, args.size, args.size, 1)).astype(np.float32)),
            torch.tensor([[2.0, 0.5]], dtype=torch.float32),
            torch.from_numpy(rng.normal(0, 0.5, size=(1, state_layers, args.hidden_size)).astype(np.float32)),
            torch.tensor([[1]], dtype=torch.int64),
            torch.tensor([[mask]], dtype=torch.float32),
        )

    example = inputs(1.0)
    names = ["depth", "pointgoal", "hidden_state", "prev_action", "mask"]
    with torch.no_grad():
        torch.onnx.export(
            wrapper, example, args.out, input_names=names, output_names=["logits", "hidden_state_out"],
            opset_version=args.opset, do_constant_folding=True, dynamo=False,
        )
    onnx.checker.check_model(onnx.load(args.out))

    session = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    shapes = {i.name: i.shape for i in session.get_inputs()}
    assert shapes["depth"] == [1, args.size, args.size, 1], shapes
    assert shapes["pointgoal"] == [1, 2], shapes
    assert shapes["hidden_state"] == [1, state_layers, args.hidden_size], shapes
    worst = 0.0
    for mask in (0.0, 1.0):  # the first step of an episode and a later one
        feed = inputs(mask)
        with torch.no_grad():
            logits, states = (t.numpy() for t in wrapper(*feed))
        got_logits, got_states = session.run(None, dict(zip(names, (t.numpy() for t in feed))))
        worst = max(worst, float(np.abs(got_logits - logits).max()), float(np.abs(got_states - states).max()))
    print(f"exported {args.out}: hidden state [1,{state_layers},{args.hidden_size}], max |onnx - torch| = {worst:.2e}")
    if worst > 1e-3:
        sys.exit("ONNX Runtime and PyTorch disagree")


if __name__ == "__main__":
    main()
