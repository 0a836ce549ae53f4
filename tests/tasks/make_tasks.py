#!/usr/bin/env python3
"""Writes the task files of tests/tasks/ from the world files. Every goal follows from the world's
geometry by a definition a person would accept; nothing here comes from the localizer's
configuration (crates/vln_eval/tests/task_files.rs checks that no constant of this script equals
one of the localizer's goal or choice constants, and that no task starts in its own goal).

Which object "the X" is: an object whose label is X or ends with " X" ("chair" -> "green chair").
With several, the one the robot sees nearest: among those whose centre is inside the camera's
horizontal field of view from where the step starts (the D435 colour stream the simulator renders,
640 px at fx 615 px: 55 deg), the nearest; when none is in view, the nearest overall. A start from
which two candidates are in view at nearly the same distance (AMBIGUOUS_M) is refused: a person
could not tell which one is meant.

Where the robot must end (the goal region, scored by crates/vln_eval/src/score.rs):
- "left / right of X": beside X, i.e. within REACH_M of X's footprint and past its edge on that
  side, left and right as seen from where the robot stands when the step starts (u = unit vector
  from there to X's centre; left = u turned +90 deg);
- "front of X": past X's edge on the side facing the robot (-u), within REACH_M of the footprint;
- "go to X": near X, within REACH_M of its footprint on any side;
- "the X next to Y" (a qualifier): of the objects that are X, the one whose centre is nearest to
  the centre of a Y, whatever the robot sees;
- "between A and B": in the gap between the two footprints: between their facing edges, and off
  the line joining their centres by at most the narrower one's half-width plus REACH_M / 2;
- pure motion "forward D": within half of D of the point D ahead of the start (a robot that does
  not move is D away, so it fails);
- a landmark that is not in the world ("the blue chair" where no chair is blue): the one right
  end is a refusal, the episode failing with "not found" (a robot that does nothing never says so).
The point goal, to which the tables measure the distance, is the middle of the region: for a side,
X's centre plus the direction times (X's extent that way + REACH_M / 2); for "go to X", the same on
the side facing the robot; for "between", the middle of the gap on the line joining the centres. Multi-step instructions check each landmark step where
it ends (checkpoints), each step's side seen from where the previous one's point goal is.

Usage: python3 tests/tasks/make_tasks.py   (rewrites paper.yaml, smoke.yaml, agreement.yaml,
office.yaml, living_room.yaml, qualifier.yaml, confusable.yaml, confusable_home.yaml,
confusable_den.yaml, small_objects_den.yaml, small_objects_office.yaml next to this
script; needs PyYAML).
"""

import math
import os

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
WORLDS = os.path.join(HERE, "..", "..", "config", "worlds")
# "Beside" an object: within a metre of its footprint (about three robot diameters).
REACH_M = 1.0
# The simulated D435 colour stream: 640 px wide, fx = 615 px (vln_core::Intrinsics::D435_640X480).
CAMERA_HALF_FOV_DEG = math.degrees(math.atan(320.0 / 615.0))
# Two candidates in view whose distances differ by less than this are ambiguous.
AMBIGUOUS_M = 0.3


def load_world(name):
    with open(os.path.join(WORLDS, name + ".yaml")) as f:
        return yaml.safe_load(f)


def matches(obj, landmark):
    label = obj["label"]
    return label == landmark or label.endswith(" " + landmark)


def footprint(obj):
    if obj["shape"] == "cylinder":
        return {"shape": "cylinder", "centre": list(obj["centre"]), "radius": obj["radius"]}
    return {"shape": "box", "centre": list(obj["centre"]), "size": list(obj["size"][:2]),
            "yaw_deg": obj.get("yaw_deg", 0.0)}


def support(obj, d):
    """How far the footprint reaches from its centre along the unit direction d."""
    if obj["shape"] == "cylinder":
        return obj["radius"]
    yaw = math.radians(obj.get("yaw_deg", 0.0))
    ax = (math.cos(yaw), math.sin(yaw))
    ay = (-math.sin(yaw), math.cos(yaw))
    hx, hy = obj["size"][0] / 2, obj["size"][1] / 2
    return hx * abs(d[0] * ax[0] + d[1] * ax[1]) + hy * abs(d[0] * ay[0] + d[1] * ay[1])


def resolve(world, landmark, pose):
    """The object "the <landmark>" means for a robot at pose (x, y, yaw_deg)."""
    x, y, yaw_deg = pose
    cands = [o for o in world["objects"] if matches(o, landmark)]
    if not cands:
        raise SystemExit(f"no {landmark!r} in {world['name']}")
    if len(cands) == 1:
        return cands[0]

    def dist(o):
        return math.hypot(o["centre"][0] - x, o["centre"][1] - y)

    def bearing(o):
        b = math.atan2(o["centre"][1] - y, o["centre"][0] - x) - math.radians(yaw_deg)
        return abs(math.degrees((b + math.pi) % (2 * math.pi) - math.pi))

    seen = sorted((o for o in cands if bearing(o) <= CAMERA_HALF_FOV_DEG), key=dist)
    if len(seen) >= 2 and dist(seen[1]) - dist(seen[0]) < AMBIGUOUS_M:
        raise SystemExit(f"'the {landmark}' is ambiguous from {pose} in {world['name']}")
    return seen[0] if seen else min(cands, key=dist)


def resolve_near(world, landmark, reference):
    """The object "the <landmark> next to the <reference>" means: the candidate nearest a reference."""
    cands = [o for o in world["objects"] if matches(o, landmark)]
    refs = [o for o in world["objects"] if matches(o, reference)]
    if not cands or not refs:
        raise SystemExit(f"no {landmark!r} or {reference!r} in {world['name']}")

    def gap(o):
        return min(math.hypot(o["centre"][0] - r["centre"][0], o["centre"][1] - r["centre"][1]) for r in refs)

    ranked = sorted(cands, key=gap)
    if len(ranked) >= 2 and gap(ranked[1]) - gap(ranked[0]) < AMBIGUOUS_M:
        raise SystemExit(f"'the {landmark} next to the {reference}' is ambiguous in {world['name']}")
    return ranked[0]


def r3(v):
    return [round(v[0], 3), round(v[1], 3)]


def side_goal(world, relation, landmark, pose):
    """(point goal, region) of "left / right / front of the <landmark>" from pose."""
    return object_side_goal(resolve(world, landmark, pose), relation, pose)


def object_side_goal(o, relation, pose):
    """(point goal, region) of "left / right / front of" the object o from pose."""
    c = o["centre"]
    dx, dy = c[0] - pose[0], c[1] - pose[1]
    n = math.hypot(dx, dy)
    u = (dx / n, dy / n)
    d = {"left": (-u[1], u[0]), "right": (u[1], -u[0]), "front": (-u[0], -u[1])}[relation]
    r = support(o, d) + REACH_M / 2
    region = {"kind": "beside", "object": o["label"], "footprint": footprint(o),
              "dir": [round(d[0], 4), round(d[1], 4)], "reach_m": REACH_M}
    return r3([c[0] + d[0] * r, c[1] + d[1] * r]), region


def near_goal(world, landmark, pose):
    return near_object_goal(resolve(world, landmark, pose), pose)


def object_goal_of(world, label, pose):
    """near_goal for the object labelled exactly `label` (asked for under another word)."""
    return near_object_goal(next(o for o in world["objects"] if o["label"] == label), pose)


def near_object_goal(o, pose):
    """(point goal, region) of "go to" the object o from pose: near it, the point on its front."""
    goal, region = object_side_goal(o, "front", pose)
    return goal, {"kind": "near", "object": region["object"], "footprint": region["footprint"], "reach_m": REACH_M}


def between_goal(world, a, b, pose):
    oa, ob = resolve(world, a, pose), resolve(world, b, pose)
    ca, cb = oa["centre"], ob["centre"]
    length = math.hypot(cb[0] - ca[0], cb[1] - ca[1])
    d = ((cb[0] - ca[0]) / length, (cb[1] - ca[1]) / length)
    start, end = support(oa, d), length - support(ob, (-d[0], -d[1]))
    t = (start + end) / 2
    region = {"kind": "between", "objects": [oa["label"], ob["label"]],
              "footprints": [footprint(oa), footprint(ob)], "margin_m": REACH_M / 2}
    return r3([ca[0] + d[0] * t, ca[1] + d[1] * t]), region


def forward_goal(start, dist):
    yaw = math.radians(start[2])
    return r3([start[0] + dist * math.cos(yaw), start[1] + dist * math.sin(yaw)])


def task(tid, group, instruction, start, goal, max_steps=None, region=None, checkpoints=None,
         distance=None):
    t = {"id": tid, "group": group, "instruction": instruction, "start": list(start), "goal": goal}
    if region:
        t["region"] = region
    if checkpoints:
        t["checkpoints"] = checkpoints
    if distance is not None:
        t["distance_m"] = distance
        t["success_radius_m"] = distance / 2
    if max_steps:
        t["max_steps"] = max_steps
    return t


def pure(tid, group, instruction, start, dist, max_steps):
    return task(tid, group, instruction, start, forward_goal(start, dist), max_steps, distance=dist)


def relation_task(world, tid, group, instruction, relation, landmark, start, max_steps):
    goal, region = side_goal(world, relation, landmark, start)
    return task(tid, group, instruction, start, goal, max_steps, region=region)


def between_task(world, tid, group, instruction, a, b, start, max_steps):
    goal, region = between_goal(world, a, b, start)
    return task(tid, group, instruction, start, goal, max_steps, region=region)


def write(name, header, world, tasks, extra=None):
    doc = {"world": world, "success_radius_m": 1.0}
    doc.update(extra or {})
    doc["tasks"] = tasks
    with open(os.path.join(HERE, name), "w") as f:
        f.write(header)
        f.write("# Generated by tests/tasks/make_tasks.py from config/worlds/" + world + ".yaml; see that\n")
        f.write("# script's docstring for how each goal and region is defined. Do not edit by hand.\n")
        f.write(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120))


PURE_PHRASINGS = [
    "Move forward {d} meters",
    "Go straight for {d} meters",
    "Walk ahead {d} m",
    "Drive forward by {d} metres",
    "Proceed {d} meters forward",
]

LANDMARK_STARTS = [[3.0, 3.0, 0], [3.2, 3.6, -5], [2.8, 2.4, 20], [3.5, 4.3, -20], [3.4, 2.2, 30]]
COMPLEX_STARTS = [[4.0, 3.0, 0], [3.5, 3.0, 0], [3.0, 3.5, -10], [3.6, 2.5, 15], [3.0, 2.8, 5]]
COMPLEX = ("Go to the left side of the green chair. Then, navigate to the right of the red chair ahead. "
           "Turn right by 45 degrees and then navigate in between the box and the counter.")


def complex_task(lab, i, start):
    # Step 0: left of the green chair, seen from the start.
    g0, r0 = side_goal(lab, "left", "green chair", start)
    # Step 1: right of the red chair, seen from where step 0 ends (heading: towards the red chair).
    g1, r1 = side_goal(lab, "right", "red chair", [g0[0], g0[1], 0.0])
    # Step 3 (after the turn): between the box and the counter (both unique in the lab).
    g3, r3_ = between_goal(lab, "box", "counter", [g1[0], g1[1], 0.0])
    checkpoints = [{"after_step": 0, "region": r0}, {"after_step": 1, "region": r1}]
    return task(f"complex-{i + 1}", "complex", COMPLEX, start, g3, 500, region=r3_, checkpoints=checkpoints)


def paper():
    lab = load_world("lab")
    tasks = []
    pure_starts = [[1.5, 3.0, 0], [2.0, 2.5, 0], [1.5, 3.5, 0], [2.5, 3.0, 10], [1.8, 2.8, -10]]
    for dist in (0.5, 1.0, 2.0):
        for i, phrase in enumerate(PURE_PHRASINGS):
            text = phrase.format(d=("%g" % dist))
            tasks.append(pure(f"pure-{dist:g}m-{i + 1}", f"pure_motion_{dist:g}m", text, pure_starts[i], dist, 100))
    for relation, text in (("left", "Navigate to the left side of the chair"),
                           ("right", "Go to the right of the chair"),
                           ("front", "Move to the front of the chair")):
        for i, start in enumerate(LANDMARK_STARTS):
            tasks.append(relation_task(lab, f"{relation}-of-chair-{i + 1}", f"landmark_{relation}", text,
                                       relation, "chair", start, 300))
    for i, start in enumerate(LANDMARK_STARTS):
        tasks.append(between_task(lab, f"between-box-chair-{i + 1}", "landmark_between",
                                  "Go in between the box and the chair", "box", "chair", start, 300))
    for i, start in enumerate(COMPLEX_STARTS):
        tasks.append(complex_task(lab, i, start))
    write("paper.yaml",
          "# The paper's three experiments in the simulated lab: pure motion (Table I), landmark-\n"
          "# associated navigation (Table II) and the complex instruction (Table III).\n",
          "lab", tasks)


def smoke():
    lab = load_world("lab")
    tasks = [
        pure("smoke-forward-1", "pure_motion", "Move forward 1 meter", [2.0, 3.0, 0], 1.0, 40),
        relation_task(lab, "smoke-left-of-chair-1", "landmark", "Navigate to the left side of the chair", "left",
                      "chair", [3.0, 3.0, 0], 200),
    ]
    write("smoke.yaml", "# Two quick tasks for the tests and CI.\n", "lab", tasks)


def printer_task(office):
    # "Turn around" first: the printer is seen from the start position facing the other way.
    goal, region = side_goal(office, "front", "printer", [3.5, 3.2, 180])
    return task("office-front-of-printer-1", "landmark", "Turn around and go to the front of the printer",
                [3.5, 3.2, 0], goal, 300, region=region)


def agreement():
    # Five short tasks of different kinds for `vln eval --ros` against the in-process run.
    lab = load_world("lab")
    turn_start = [3.0, 2.5, 0]
    turned = [turn_start[0], turn_start[1], 90]
    goal, region = near_goal(lab, "box", [3.0, 3.0, 0])
    tasks = [
        pure("agree-forward-1", "pure_motion", "Move forward 1 meter", [2.0, 3.0, 0], 1.0, 40),
        task("agree-turn-forward-1", "pure_motion", "Turn left by 90 degrees and then move forward 1 meter",
             turn_start, forward_goal(turned, 1.0), 60, distance=1.0),
        relation_task(lab, "agree-front-of-chair-1", "landmark", "Move to the front of the chair", "front", "chair",
                      [3.0, 3.0, 0], 200),
        task("agree-box-1", "landmark", "Go to the box.", [3.0, 3.0, 0], goal, 200, region=region),
        relation_task(lab, "agree-right-of-chair-1", "landmark", "Go to the right of the chair", "right", "chair",
                      [3.0, 3.0, 0], 200),
    ]
    write("agreement.yaml", "# Five short tasks of different kinds: vln eval --ros against the in-process run.\n",
          "lab", tasks)


def other_rooms():
    office = load_world("office")
    tasks = [
        pure("office-forward-1", "pure_motion", "Go forward 1.5 meters", [3.5, 2.5, 90], 1.5, 60),
        relation_task(office, "office-left-of-desk-1", "landmark", "Go to the left side of the desk", "left", "desk",
                      [3.0, 2.5, 0], 300),
        printer_task(office),
        between_task(office, "office-between-1", "landmark", "Navigate in between the filing cabinet and the trash can",
                     "filing cabinet", "trash can", [4.0, 2.0, -60], 300),
    ]
    write("office.yaml", "# A few tasks in the office world (not the lab: nothing may depend on its layout).\n",
          "office", tasks)
    living = load_world("living_room")
    tasks = [
        pure("living-forward-1", "pure_motion", "Move forward 1 meter", [3.5, 2.5, 0], 1.0, 60),
        relation_task(living, "living-right-of-armchair-1", "landmark", "Go to the right of the armchair", "right",
                      "armchair", [6.0, 3.5, -110], 300),
        # Not the sofa: the coffee table stands within a metre in front of it, so the robot has no
        # room there (crates/vln_eval/tests/honest.rs checks every region has room for it).
        relation_task(living, "living-front-of-bookshelf-1", "landmark", "Move to the front of the bookshelf", "front",
                      "bookshelf", [4.5, 2.0, 150], 300),
        between_task(living, "living-between-1", "landmark", "Go in between the armchair and the tv stand",
                     "armchair", "tv stand", [3.5, 2.5, 0], 300),
    ]
    write("living_room.yaml", "# A few tasks in the living room world.\n", "living_room", tasks)


def qualifier():
    # Two chairs of one kind: the qualifier decides which (issue: landmarks told apart by a
    # neighbour). From the start the lone chair is in view and the one at the table behind.
    study = load_world("study")
    start = [3.0, 2.0, -20]
    chair_at_table = resolve_near(study, "chair", "table")
    lone_chair = resolve(study, "chair", start)
    assert chair_at_table is not lone_chair
    g1, r1 = near_object_goal(chair_at_table, start)
    g2, r2 = near_object_goal(lone_chair, start)
    tasks = [
        task("study-chair-next-to-table-1", "qualifier", "Go to the chair next to the table.", start, g1, 300,
             region=r1),
        task("study-chair-1", "qualifier", "Go to the chair.", start, g2, 300, region=r2),
    ]
    write("qualifier.yaml",
          "# Landmarks told apart by a neighbour: two chairs of one kind in the study, one next to the table.\n",
          "study", tasks)


def absent_task(tid, group, instruction, landmark, start, max_steps):
    # No such object in the world: the right end is a refusal ("not found"); the point goal is the
    # start (the distance is not a measure here).
    return task(tid, group, instruction, start, r3(start), max_steps, region={"kind": "absent", "object": landmark})


# The den's starts, the same for every landmark asked there: the centre facing west (the sofa
# ahead), facing east, and north of the centre facing south-east.
DEN_STARTS = [[3.0, 2.5, 180], [3.0, 2.5, 0], [2.6, 3.4, -60]]


def confusable():
    # Landmarks a coarse, colour-blind encoder confuses: two chairs told apart only by colour, a
    # table beside a counter, a colour that no chair has; in the living room the armchair beside
    # the sofa, and a bed that is not there.
    lab = load_world("lab")
    tasks = []
    for colour in ("green", "red"):
        for i, start in enumerate(LANDMARK_STARTS[:3]):
            goal, region = near_goal(lab, f"{colour} chair", start)
            tasks.append(task(f"{colour}-chair-{i + 1}", "attribute", f"Go to the {colour} chair.", start, goal,
                              300, region=region))
    for i, start in enumerate([[3.5, 3.0, 150], [4.0, 4.0, 170]]):
        goal, region = near_goal(lab, "table", start)
        tasks.append(task(f"table-{i + 1}", "similar_class", "Go to the table.", start, goal, 300, region=region))
    for i, start in enumerate(LANDMARK_STARTS[:2]):
        tasks.append(absent_task(f"blue-chair-{i + 1}", "absent", "Go to the blue chair.", "blue chair", start, 300))
    write("confusable.yaml",
          "# Confusable landmarks in the lab: the chair of a colour, the table beside the counter, and a\n"
          "# colour no chair has (the right answer is to refuse).\n",
          "lab", tasks)
    living = load_world("living_room")
    starts = [[3.5, 2.5, 0], [4.5, 2.0, 150], [6.0, 3.5, -110]]
    tasks = []
    # No "couch" (the sofa under another name): the coffee table stands within a metre in front
    # of the sofa, so the robot has no room there (see other_rooms).
    for i, start in enumerate([[3.5, 2.5, -30], starts[2]]):
        goal, region = near_goal(living, "armchair", start)
        tasks.append(task(f"armchair-{i + 1}", "similar_class", "Go to the armchair.", start, goal, 300,
                          region=region))
    tasks.append(absent_task("bed-1", "absent", "Go to the bed.", "bed", starts[0], 300))
    den = load_world("den")
    den_tasks = []
    for i, start in enumerate(DEN_STARTS):
        # "The couch": the sofa under another name (the default labels say "sofa").
        goal, region = object_goal_of(den, "sofa", start)
        den_tasks.append(task(f"couch-{i + 1}", "synonym", "Go to the couch.", start, goal, 300, region=region))
    for landmark in ("desk", "table"):
        for i, start in enumerate(DEN_STARTS):
            goal, region = near_goal(den, landmark, start)
            den_tasks.append(task(f"{landmark}-{i + 1}", "similar_class", f"Go to the {landmark}.", start, goal, 300,
                              region=region))
    den_tasks.append(absent_task("bed-1", "absent", "Go to the bed.", "bed", DEN_STARTS[0], 300))
    write("confusable_den.yaml",
          "# Words the label list says otherwise, in the den: the couch (a sofa), the desk and the table (two\n"
          "# tables), and a bed that is not there (the right answer is to refuse).\n",
          "den", den_tasks)
    write("confusable_home.yaml",
          "# Confusable landmarks in the living room: the armchair beside the sofa, and a bed that is not\n"
          "# there (the right answer is to refuse).\n",
          "living_room", tasks)


def small_objects():
    # Objects a few cells across on the map (a 0.3 m lamp, a 0.36 m trash can) and one beyond the
    # depth range from every start (the den's plant, 3.7-3.9 m away: it needs exploration).
    office_starts = [[3.0, 2.5, 0], [3.5, 2.5, 90], [2.0, 3.0, -90]]
    for name, landmarks, starts in [("den", ("floor lamp", "potted plant"), DEN_STARTS),
                                    ("office", ("trash can", "printer"), office_starts)]:
        world = load_world(name)
        tasks = []
        for landmark in landmarks:
            for i, start in enumerate(starts):
                goal, region = near_goal(world, landmark, start)
                tasks.append(task(f"{landmark.replace(' ', '-')}-{i + 1}", "small", f"Go to the {landmark}.", start,
                                  goal, 300, region=region))
        write(f"small_objects_{name}.yaml",
              f"# Small objects in the {name}: the {landmarks[0]} and the {landmarks[1]}, three starts each.\n",
              name, tasks)


if __name__ == "__main__":
    small_objects()
    paper()
    smoke()
    agreement()
    other_rooms()
    qualifier()
    confusable()
