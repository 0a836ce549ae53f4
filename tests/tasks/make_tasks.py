#!/usr/bin/env python3
"""Writes the task files of tests/tasks/ from the world files. Every goal follows from the world's
geometry by a definition a person would accept; nothing here comes from the localizer's
configuration (crates/vln_eval/tests/honest.rs checks that no constant of this script equals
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

Multi-room worlds (multi_room_<world>.yaml; house_a, apartment_b, office_c): every landmark named
there is the only one of its kind in the world, and only "go to X" and "between A and B" are asked
(left / right / front are seen from the start, meaningless for a landmark first seen from another
room). Interior walls are full height; objects hide nothing.
- In sight: an object is in sight from a point when some straight segment from the point to a point
  of the object's footprint outline (sampled SIGHT_SAMPLE_M apart) passes through the inside of no
  interior wall.
- Groups: in_room, the landmark is in the start's room (the world's rooms: rectangles between wall
  centre lines, MULTI_ROOM), in sight from the start and within IN_ROOM_RANGE_M of it; out_of_sight,
  every landmark of the step is in another room and not in sight from the start; cross_room, two
  steps, the first one's landmark out of sight, checked where each step ends.
- "Go to X" out of sight of where the step starts: the point goal is on the side facing where the
  robot first sees X, the first point of the shortest route to X's region from which X is in sight
  (the start itself when X is in sight from there).
- Shortest route: over ROUTE_GRID_M cells where the robot's disc (ROBOT_RADIUS_M) is free, from
  where the step starts to the nearest cell of the region from which the landmarks are in sight
  (regions are distances to footprints and would reach through walls otherwise), pulled straight.
  Its moving actions: a turn action per TURN_STEP_DEG of heading change, a forward action per
  FORWARD_STEP_M. max_steps = ROUTE_FACTOR x the route's actions + a look-around (360 deg of turn
  actions) per step, rounded up to ten, and at least 300 as in the other landmark sets.
- Checked: starts are free floor and in no region of their world's tasks, point goals are free
  floor, and no free part of a region lies behind a wall from its landmarks (so a landmark stands
  more than REACH_M from the rooms on the other side of its walls).

Usage: python3 tests/tasks/make_tasks.py   (rewrites paper.yaml, smoke.yaml, agreement.yaml,
office.yaml, living_room.yaml, qualifier.yaml, confusable.yaml, confusable_home.yaml,
confusable_den.yaml, small_objects_den.yaml, small_objects_office.yaml,
multi_room_{house_a,apartment_b,office_c}.yaml and two_rooms.yaml next to this script; needs PyYAML).
"""

import heapq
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


# --- Multi-room worlds (issue 16): landmarks in rooms the robot cannot see from its start ---------
# The simulated Kobuki (vln_sim's SimConfig defaults): the radius of its collision disc, one
# move_forward and one turn action.
ROBOT_RADIUS_M = 0.18
FORWARD_STEP_M = 0.25
TURN_STEP_DEG = 15.0
# An in-room landmark is within this of the start (Intel gives the D435's ideal depth range as 3 m).
IN_ROOM_RANGE_M = 3.0
# The step limit of a task that leaves its start room: this many times the moving actions of its
# shortest route, plus a full look-around per landmark step (an explorer crosses rooms it did not
# need, turns at each doorway and looks around before it finds the landmark).
ROUTE_FACTOR = 4
# Cells of the shortest-route search, metres; points of a footprint's outline sampled for sight.
ROUTE_GRID_M = 0.1
SIGHT_SAMPLE_M = 0.05


def wall_rects(world):
    """The interior walls as rectangles: (centre x, centre y, unit x, unit y, half length, half
    thickness)."""
    rects = []
    for w in world.get("walls") or []:
        (x0, y0), (x1, y1) = w["from"], w["to"]
        length = math.hypot(x1 - x0, y1 - y0)
        rects.append(((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / length, (y1 - y0) / length, length / 2,
                      w["thickness"] / 2))
    return rects


def crosses(p, q, rect):
    """Whether the segment p-q passes through the inside of the rectangle (touching it does not count)."""
    cx, cy, ux, uy, hx, hy = rect

    def local(pt):
        dx, dy = pt[0] - cx, pt[1] - cy
        return (dx * ux + dy * uy, -dx * uy + dy * ux)

    a, b = local(p), local(q)
    t0, t1 = 0.0, 1.0
    for k, half in ((0, hx), (1, hy)):
        d = b[k] - a[k]
        if abs(d) < 1e-12:
            if abs(a[k]) >= half:
                return False
            continue
        s0, s1 = sorted(((-half - a[k]) / d, (half - a[k]) / d))
        t0, t1 = max(t0, s0), min(t1, s1)
        if t1 - t0 <= 1e-9:
            return False
    return True


def outline(o):
    """Points of the object's footprint outline, about SIGHT_SAMPLE_M apart."""
    c = o["centre"]
    if o["shape"] == "cylinder":
        n = max(8, math.ceil(2 * math.pi * o["radius"] / SIGHT_SAMPLE_M))
        r = o["radius"]
        return [(c[0] + r * math.cos(2 * math.pi * k / n), c[1] + r * math.sin(2 * math.pi * k / n)) for k in range(n)]
    yaw = math.radians(o.get("yaw_deg", 0.0))
    hx, hy = o["size"][0] / 2, o["size"][1] / 2
    corners = [(c[0] + math.cos(yaw) * x - math.sin(yaw) * y, c[1] + math.sin(yaw) * x + math.cos(yaw) * y)
               for x, y in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]
    points = []
    for a, b in zip(corners, corners[1:] + corners[:1]):
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / SIGHT_SAMPLE_M))
        points += [(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(n)]
    return points


def in_sight(world, p, o):
    """Whether the object o can be seen from the point p: some straight line from p to a point of
    its footprint's outline passes through no interior wall (objects hide nothing here, so a
    landmark out of sight is hidden by walls alone; heights play no part, walls are full height)."""
    walls = wall_rects(world)
    return any(not any(crosses(p, s, r) for r in walls) for s in outline(o))


def bounding_radius(o):
    return o["radius"] if o["shape"] == "cylinder" else math.hypot(o["size"][0], o["size"][1]) / 2


def footprint_distance(o, p):
    """Distance from p to the object's footprint (negative inside)."""
    c = o["centre"]
    if o["shape"] == "cylinder":
        return math.hypot(p[0] - c[0], p[1] - c[1]) - o["radius"]
    return rect_distance(c, math.radians(o.get("yaw_deg", 0.0)), o["size"][0] / 2, o["size"][1] / 2, p)


def rect_distance(c, yaw, hx, hy, p):
    dx, dy = p[0] - c[0], p[1] - c[1]
    lx, ly = dx * math.cos(yaw) + dy * math.sin(yaw), -dx * math.sin(yaw) + dy * math.cos(yaw)
    qx, qy = abs(lx) - hx, abs(ly) - hy
    return math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)


def region_contains(region, p):
    """crates/vln_eval/src/score.rs's GoalRegion::contains for "near" and "between"."""
    def as_object(f):
        if f["shape"] == "cylinder":
            return {"shape": "cylinder", "centre": f["centre"], "radius": f["radius"]}
        return {"shape": "box", "centre": f["centre"], "size": f["size"], "yaw_deg": f["yaw_deg"]}

    if region["kind"] == "near":
        return footprint_distance(as_object(region["footprint"]), p) <= region["reach_m"]
    assert region["kind"] == "between", region
    a, b = (as_object(f) for f in region["footprints"])
    ca, cb = a["centre"], b["centre"]
    length = math.hypot(cb[0] - ca[0], cb[1] - ca[1])
    d = ((cb[0] - ca[0]) / length, (cb[1] - ca[1]) / length)
    n = (-d[1], d[0])
    along = (p[0] - ca[0]) * d[0] + (p[1] - ca[1]) * d[1]
    across = (p[0] - ca[0]) * n[0] + (p[1] - ca[1]) * n[1]
    half_width = min(support(a, n), support(b, n)) + region["margin_m"]
    return support(a, d) <= along <= length - support(b, (-d[0], -d[1])) and abs(across) <= half_width


class Floor:
    """Where the robot's disc fits (on a ROUTE_GRID_M grid), and shortest routes over it."""

    def __init__(self, world):
        self.world = world
        self.walls = wall_rects(world)
        self.bounds = [(o, bounding_radius(o)) for o in world["objects"]]
        self.nx, self.ny = (int(round(s / ROUTE_GRID_M)) for s in world["size"])
        self.free = [[self.clearance(self.centre((i, j))) >= 0 for j in range(self.ny)] for i in range(self.nx)]

    def centre(self, cell):
        return ((cell[0] + 0.5) * ROUTE_GRID_M, (cell[1] + 0.5) * ROUTE_GRID_M)

    def cell(self, p):
        return (min(self.nx - 1, int(p[0] / ROUTE_GRID_M)), min(self.ny - 1, int(p[1] / ROUTE_GRID_M)))

    def clearance(self, p):
        """Distance from the robot's disc at p to the nearest wall or object (negative: it overlaps)."""
        sx, sy = self.world["size"]
        d = min(p[0], p[1], sx - p[0], sy - p[1])
        for cx, cy, ux, uy, hx, hy in self.walls:
            d = min(d, rect_distance((cx, cy), math.atan2(uy, ux), hx, hy, p))
        for o, bound in self.bounds:
            if math.hypot(p[0] - o["centre"][0], p[1] - o["centre"][1]) - bound < d:
                d = min(d, footprint_distance(o, p))
        return d - ROBOT_RADIUS_M

    def is_free(self, p):
        i, j = self.cell(p)
        return self.free[i][j]

    def segment_free(self, a, b):
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / (ROUTE_GRID_M / 4)))
        return all(self.is_free((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n))
                   for k in range(n + 1))

    def route(self, start, region, objs):
        """The shortest route (8-connected cells, no corner cut) from the point start to the nearest
        free cell whose centre is in region and from which the objects objs are in sight (a region
        reaches through walls, the robot should not): the points start, cell centres..., end."""
        first = self.cell(start)
        assert self.free[first[0]][first[1]], f"{self.world['name']}: {start} is not free floor"
        parent, done = {first: None}, set()
        cost = {first: 0.0}
        heap = [(0.0, first)]
        while heap:
            c, cur = heapq.heappop(heap)
            if cur in done:
                continue
            done.add(cur)
            here = self.centre(cur)
            if region_contains(region, here) and all(in_sight(self.world, here, o) for o in objs):
                cells = []
                while cur is not None:
                    cells.append(cur)
                    cur = parent[cur]
                return [tuple(start)] + [self.centre(k) for k in reversed(cells)][1:]
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    nxt = (cur[0] + di, cur[1] + dj)
                    if (di, dj) == (0, 0) or not (0 <= nxt[0] < self.nx and 0 <= nxt[1] < self.ny):
                        continue
                    corner_free = self.free[cur[0] + di][cur[1]] and self.free[cur[0]][cur[1] + dj]
                    if not (self.free[nxt[0]][nxt[1]] and corner_free):
                        continue
                    nc = c + ROUTE_GRID_M * math.hypot(di, dj)
                    if nc < cost.get(nxt, math.inf):
                        cost[nxt], parent[nxt] = nc, cur
                        heapq.heappush(heap, (nc, nxt))
        raise SystemExit(f"{self.world['name']}: no route from {start} to {region}")

    def taut(self, points):
        """The route pulled straight: from each corner, the farthest later point seen along free floor."""
        out, i = [points[0]], 0
        while i < len(points) - 1:
            j = i + 1
            while j + 1 < len(points) and self.segment_free(points[i], points[j + 1]):
                j += 1
            out.append(points[j])
            i = j
        return out


def route_actions(points, yaw_deg):
    """Moving actions to drive the polyline from heading yaw_deg: turns of TURN_STEP_DEG towards each
    leg, forward steps of FORWARD_STEP_M along it. Returns (actions, final heading)."""
    actions, heading, length = 0, yaw_deg, 0.0
    for a, b in zip(points, points[1:]):
        h = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
        actions += math.ceil(abs((h - heading + 180) % 360 - 180) / TURN_STEP_DEG - 1e-9)
        heading, length = h, length + math.hypot(b[0] - a[0], b[1] - a[1])
    return actions + math.ceil(length / FORWARD_STEP_M - 1e-9), heading


def room_of(rooms, p):
    inside = [name for name, (x0, y0, x1, y1) in rooms.items() if x0 <= p[0] <= x1 and y0 <= p[1] <= y1]
    assert len(inside) == 1, (p, inside)
    return inside[0]


def the_only(world, landmark):
    """The one object "the <landmark>" can be: a landmark of these sets is unique in its world."""
    cands = [o for o in world["objects"] if matches(o, landmark)]
    assert len(cands) == 1, f"{world['name']}: 'the {landmark}' is not unique: {[o['label'] for o in cands]}"
    return cands[0]


def multi_room_steps(world, floor, start, steps):
    """Goals of the landmark steps [(landmark,) = go to, (a, b) = in between], each from where the
    previous one's point goal is. "Go to X" is seen from where the robot first sees X: the start
    when X is in sight from there, else the first point of the shortest route to X's region from
    which X is in sight. Returns [(goal, region)] and the moving actions of the shortest route
    through the regions in turn."""
    out, pose, actions = [], list(start), 0
    for names in steps:
        objs = [the_only(world, n) for n in names]
        if len(objs) == 1:
            _, region = near_object_goal(objs[0], pose)
            path = floor.route(pose[:2], region, objs)
            seen = next(p for p in path if in_sight(world, p, objs[0]))
            goal, region = near_object_goal(objs[0], [seen[0], seen[1], 0.0])
        else:
            goal, region = between_goal(world, names[0], names[1], pose)
            path = floor.route(pose[:2], region, objs)
        assert region_contains(region, goal) and floor.clearance(goal) >= 0, (world["name"], names, goal)
        n, heading = route_actions(floor.taut(path), pose[2])
        actions += n
        out.append((goal, region))
        pose = [goal[0], goal[1], heading]
    return out, actions


def step_text(names):
    if len(names) == 1:
        return f"go to the {names[0]}"
    return f"go in between the {names[0]} and the {names[1]}"


# Per world: its rooms (rectangles between wall centre lines, x0 y0 x1 y1), the starts (free
# floor, named by their room), and the landmark steps of each group from a start. The worlds'
# own comments describe the rooms and doorways.
MULTI_ROOM = {
    "house_a": {
        "rooms": {"living room": [0.0, 0.0, 6.5, 3.6], "hallway": [0.0, 3.6, 6.5, 4.8],
                  "bedroom": [0.0, 4.8, 4.4, 8.0], "bathroom": [4.4, 4.8, 6.5, 8.0],
                  "kitchen": [6.5, 0.0, 11.0, 4.8], "dining room": [6.5, 4.8, 11.0, 8.0]},
        "starts": {"living": [4.6, 1.7, 180], "kitchen": [8.6, 2.4, 150]},
        "in_room": [("living", ("sofa",)), ("living", ("bookshelf",)), ("kitchen", ("refrigerator",))],
        "out_of_sight": [("living", ("refrigerator",)), ("living", ("wardrobe",)), ("kitchen", ("bed",)),
                         ("kitchen", ("sink", "toilet"))],
        "cross_room": [("living", [("refrigerator",), ("bed", "wardrobe")]),
                       ("kitchen", [("bookshelf",), ("sink", "toilet")])],
    },
    "apartment_b": {
        "rooms": {"hallway": [4.2, 0.0, 5.4, 6.0], "living room": [0.0, 6.0, 10.0, 9.0],
                  "bedroom": [0.0, 2.8, 4.2, 6.0], "bathroom": [0.0, 0.0, 4.2, 2.8],
                  "nursery": [5.4, 0.0, 10.0, 3.6], "study": [5.4, 3.6, 10.0, 6.0]},
        "starts": {"living": [5.2, 7.2, 180], "nursery": [7.0, 1.2, 90], "hall": [4.8, 1.2, 90]},
        "in_room": [("living", ("piano",)), ("living", ("tv monitor",)), ("nursery", ("crib",))],
        "out_of_sight": [("living", ("bed",)), ("living", ("bathtub",)), ("living", ("desk", "bookshelf")),
                         ("nursery", ("refrigerator",))],
        "cross_room": [("living", [("bathtub",), ("desk", "bookshelf")]),
                       ("hall", [("crib",), ("piano",)])],
    },
    "office_c": {
        "rooms": {"corridor": [0.0, 3.5, 12.0, 4.9], "office A": [0.0, 0.0, 4.0, 3.5],
                  "office B": [4.0, 0.0, 8.0, 3.5], "meeting room": [8.0, 0.0, 12.0, 3.5],
                  "kitchenette": [0.0, 4.9, 4.5, 8.0], "lounge": [4.5, 4.9, 12.0, 8.0]},
        "starts": {"office": [2.0, 2.3, 0], "lounge": [6.5, 6.3, 0]},
        "in_room": [("office", ("bookshelf",)), ("office", ("armchair",)), ("lounge", ("sofa",))],
        "out_of_sight": [("office", ("refrigerator",)), ("office", ("whiteboard",)),
                         ("office", ("sofa", "vending machine")), ("lounge", ("armchair",))],
        "cross_room": [("office", [("refrigerator",), ("sofa", "vending machine")]),
                       ("lounge", [("whiteboard",), ("armchair",)])],
    },
    # The smallest home with a landmark out of sight, for the over-ROS exploration test
    # (crates/vln_cli/tests/eval_ros.rs); not one of the benchmark's multi-room worlds.
    "two_rooms": {
        "file": "two_rooms.yaml",
        "rooms": {"living room": [0.0, 0.0, 4.0, 4.0], "kitchen": [4.0, 0.0, 8.0, 4.0]},
        "starts": {"living": [2.4, 1.9, 90]},
        "in_room": [],
        "out_of_sight": [("living", ("refrigerator",))],
        "cross_room": [],
    },
}


def multi_room():
    for name, spec in MULTI_ROOM.items():
        world = load_world(name)
        floor = Floor(world)
        rooms, starts = spec["rooms"], spec["starts"]
        tasks = []
        for group in ("in_room", "out_of_sight", "cross_room"):
            for key, steps in spec[group]:
                start = starts[key]
                steps = list(steps) if group == "cross_room" else [steps]
                goals, actions = multi_room_steps(world, floor, start, steps)
                here = room_of(rooms, start)
                if group == "in_room":
                    # the landmark is in the start room, in sight and within the depth range
                    o = the_only(world, steps[0][0])
                    assert room_of(rooms, o["centre"]) == here and in_sight(world, start, o), (name, steps)
                    assert footprint_distance(o, start) <= IN_ROOM_RANGE_M, (name, steps)
                else:
                    # every landmark of the (first) step is in another room and out of sight
                    for landmark in steps[0]:
                        o = the_only(world, landmark)
                        assert room_of(rooms, o["centre"]) != here, (name, landmark)
                        assert not in_sight(world, start, o), f"{name}: the {landmark} is in sight from {start}"
                # 300 as the other landmark sets; a longer route gets ROUTE_FACTOR times its actions
                # and a look-around (a full turn) per step
                look_around = round(360 / TURN_STEP_DEG)
                max_steps = max(300, 10 * math.ceil((ROUTE_FACTOR * actions + look_around * len(steps)) / 10))
                text = ". Then ".join(step_text(s) for s in steps)
                text = text[0].upper() + text[1:] + "."
                slug = "-then-".join("-".join(n.replace(" ", "-") for n in s) for s in steps)
                goal, region = goals[-1]
                checkpoints = [{"after_step": i, "region": r} for i, (_, r) in enumerate(goals[:-1])]
                tasks.append(task(f"{slug}-{key}", group, text, start, goal, max_steps, region=region,
                                  checkpoints=checkpoints or None))
        checked = []
        for t in tasks:
            for region in [t["region"]] + [c["region"] for c in t.get("checkpoints", [])]:
                for s in starts.values():
                    assert not region_contains(region, s), f"{name}: start {s} is in a goal of {t['id']}"
                if region in checked:
                    continue
                checked.append(region)
                # no part of a region lies behind a wall (a region is a distance from footprints, so
                # a landmark must stand far enough from the walls of other rooms)
                objs = [the_only(world, label) for label in region.get("objects") or [region["object"]]]
                for i in range(floor.nx):
                    for j in range(floor.ny):
                        p = floor.centre((i, j))
                        if floor.free[i][j] and region_contains(region, p):
                            assert all(in_sight(world, p, o) for o in objs), f"{name}: {t['id']}: {p} behind a wall"
        write(spec.get("file", f"multi_room_{name}.yaml"),
              f"# Landmarks in the start room and in rooms out of sight of the start, in {name}\n"
              "# (issue 16). Groups: in_room (in the start room, in sight), out_of_sight (in another\n"
              "# room, hidden by walls), cross_room (several steps through rooms).\n",
              name, tasks)


if __name__ == "__main__":
    small_objects()
    paper()
    smoke()
    agreement()
    other_rooms()
    qualifier()
    confusable()
    multi_room()
