"""What the MoveIt Setup Assistant does for a robot cell, without the GUI: planning groups
(manipulator chain, gripper), the hand end effector, the disabled collision pairs
(Adjacent, Default, Always, Never) from seeded random sampling, the IK solver choice, and
the cell's default start (group state `home`)."""
import math
import time

import numpy as np

from ..collision.checker import CollisionChecker
from ..kinematics.arm import ArmKinematics
from .joint_space_cover import LinkGeometry, PairMemo, pair_joints, reach
from .model import RobotModelError
from .srdf import DisabledCollision, EndEffector, Group, GroupState, Srdf

ALWAYS_FRACTION = 0.95
DEFAULT_SAMPLES = 300000   # MSA uses 10000; classify_pairs says why more
ALWAYS_SAMPLES = 10000     # the first samples decide Always (MSA's count)
FLOOR_CLEARANCE = 0.05     # m: the home keeps every moving link this far above the mounting plane
HOME_CANDIDATES = 4000     # configurations tried per search radius around zero
_FIRST_CHUNK = 1000        # most pairs are decided within the first samples
_CHUNK = 20000
MEMO_COST = 3e-6           # s per sample above the cheapest pair: worth certified regions


class CellSetupError(ValueError):
    """The cell cannot be set up as asked (names the missing or unusable link)."""


# ------------------------------------------------------------------------------ groups
def _subtree(model, link):
    out, stack = [], [link]
    while stack:
        name = stack.pop()
        out.append(name)
        stack.extend(j.child for j in reversed(model.child_joints(name)))
    return out


def gripper_parts(model, base, tip):
    """(joints, links) of the tool: subtrees hanging off the chain at or below the tip's
    moving link that hold a movable joint (the finger joints and their links)."""
    chain_links = {base} | {j.child for j in model.path_joints(base, tip)}
    moving, _ = model.rigidly_attached(tip)
    joints, links = [], []
    below = [link for link in _subtree(model, moving) if link in chain_links]
    for link in below:
        for j in model.child_joints(link):
            if j.child in chain_links:
                continue
            part = _subtree(model, j.child)
            movable = [model.parent_joint(x).name for x in part if model.parent_joint(x).movable]
            if movable:
                joints += movable
                links += part
    return joints, links


def groups(model, base="base_link", tip="tool0"):
    """[manipulator, gripper (when the arm carries a tool with joints)], [hand]."""
    for role, link in (("base", base), ("tip", tip)):
        if link not in model.links:
            raise CellSetupError(f"the {role} link '{link}' is not in robot '{model.name}' "
                                 f"(links: {', '.join(model.link_order)}); name it with --{role}")
    try:
        model.path_joints(base, tip)
    except RobotModelError as exc:
        raise CellSetupError(str(exc)) from exc
    out = [Group("manipulator", chains=[(base, tip)])]
    ends = []
    joints, links = gripper_parts(model, base, tip)
    if joints:
        out.append(Group("gripper", joints=joints, links=links))
        # the hand hangs on the arm's tip: IK and grasping work on that link, and the tool
        # is rigid with it whatever link it is bolted to
        ends.append(EndEffector("hand", parent_link=tip, group="gripper", parent_group="manipulator"))
    return out, ends


# -------------------------------------------------------------------- collision pairs
def adjacent_pairs(model, geometry_links):
    """Pairs of links with geometry joined by a joint directly or through links without
    geometry (so a bare flange between the wrist and the gripper does not hide them)."""
    has_geometry = set(geometry_links)
    neighbours = {name: set() for name in model.links}
    for j in model.joints.values():
        neighbours[j.parent].add(j.child)
        neighbours[j.child].add(j.parent)
    pairs = set()
    for start in geometry_links:
        seen, stack = {start}, [start]
        while stack:
            for nxt in neighbours[stack.pop()]:
                if nxt in seen:
                    continue
                seen.add(nxt)
                if nxt in has_geometry:
                    pairs.add(frozenset((start, nxt)))
                else:
                    stack.append(nxt)
    return pairs


def default_positions(model):
    """Every joint at 0, clipped into its limits (MoveIt's default state)."""
    lo, hi = model.limits()
    return np.clip(np.zeros(len(lo)), lo, hi)


def random_configurations(model, n, rng):
    """(n, joints) uniform within the limits (unbounded joints within +-pi)."""
    lo, hi = model.limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    return rng.uniform(lo, hi, (n, len(lo)))


def pair_memo(model, geometry, a, b, max_joints=3):
    """PairMemo of links a and b when 1-3 joints (no mimic) set their relative pose, else None."""
    joints = pair_joints(model, a, b)
    if joints is None or not 1 <= len(joints) <= max_joints:
        return None
    names = list(model.joint_names)
    columns = [names.index(j.name) for j, _ in joints]
    lo, hi = model.limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)[columns]
    hi = np.where(np.isfinite(hi), hi, np.pi)[columns]
    if np.any(hi - lo <= 0):
        return None
    reaches = [reach(model, j, link, geometry.size(link)) for j, link in joints]
    return PairMemo(columns, lo, hi, reaches, lambda qs, grows: geometry.overlap_batch(a, b, qs, grows), len(names))


def classify_pairs(checker, model, samples, seed, always_fraction=ALWAYS_FRACTION, stats=None, memo_cost=MEMO_COST):
    """{frozenset pair: reason} for the link pairs that need no checking, in the order
    Adjacent, Default, Always (colliding in >= always_fraction of the first ALWAYS_SAMPLES
    samples, MSA's count: a pair that collides that often needs no more), Never (colliding
    in none of the samples). Sampling stops for a pair once neither can apply any more, so
    only never-colliding pairs see every sample.

    Why 300000 samples by default, not MSA's 10000: the rarest colliding pair of these
    cells (GP8 upper arm against the tool plate) collides in 7.5e-5 of the samples;
    10000 samples miss it with probability exp(-0.75) = 47 %, so the answer would depend
    on the seed; 300000 miss it with 2e-10. Every cell (primitives and real meshes) gives
    the same pairs for seeds 0-3 and with 3e6 samples.

    Speed: after the first samples, a pair still undecided whose relative pose depends on
    one or two joints gets the regions of those joints where it certainly does not collide
    (joint_space_cover.PairMemo); its samples there are counted as misses without a test.
    Every other sample is tested with FCL as before, so the reasons are exactly those of
    testing every sample. Which pairs get them: those whose test took `memo_cost` seconds per
    sample more than the cheapest pair's on the first samples. `stats`, a dict, receives the
    number of FCL-tested and certified samples."""
    links = checker.collision_links
    order = {name: i for i, name in enumerate(links)}
    candidates = [(a, b) for i, a in enumerate(links) for b in links[i + 1:]]
    reasons = {p: "Adjacent" for p in adjacent_pairs(model, links)}
    rest = [p for p in candidates if frozenset(p) not in reasons]
    if rest:
        hit = checker.pair_collisions_batch(default_positions(model)[None], rest)[0]
        for p, h in zip(rest, hit):
            if h:
                reasons[frozenset(p)] = "Default"
    active = [p for p in candidates if frozenset(p) not in reasons]
    hits = dict.fromkeys(active, 0)
    window = min(int(samples), ALWAYS_SAMPLES)
    allowed_misses = int(np.floor((1.0 - always_fraction) * window + 1e-9))
    always = set()
    rng = np.random.default_rng(seed)
    memos, cost = {}, {}
    tested = certified = 0
    done = 0
    while done < samples and active:
        first = done == 0
        n = min(_FIRST_CHUNK if first else (window - done if done < window else _CHUNK), samples - done)
        qs = random_configurations(model, n, rng)
        done += n
        if first:
            # one pair at a time, timed: the pairs whose test costs most per sample (FCL calls
            # for covers that keep meeting) get certified regions before the next samples
            for p in active:
                t0 = time.perf_counter()
                hits[p] += int(checker.pair_collisions_batch(qs, [p])[:, 0].sum())
                cost[p] = (time.perf_counter() - t0) / n
            tested += n * len(active)
        else:
            if cost:
                base = min(cost.values())
                geometry = LinkGeometry(model, links)
                for p in active:
                    if cost[p] - base > memo_cost:
                        memo = pair_memo(model, geometry, *p)
                        if memo is not None and memo.fraction > 0.0:
                            memos[p] = memo
                cost = {}
            direct = [p for p in active if p not in memos]
            if direct:
                counts = checker.pair_collisions_batch(qs, direct).sum(axis=0)
                tested += n * len(direct)
                for p, c in zip(direct, counts.tolist()):
                    hits[p] += c
            for p in active:
                if p in memos:
                    rows = np.flatnonzero(~memos[p].free(qs))
                    certified += n - len(rows)
                    tested += len(rows)
                    if len(rows):
                        hits[p] += int(checker.pair_collisions_batch(qs[rows], [p])[:, 0].sum())
        still = []
        for p in active:
            if hits[p] == 0:
                still.append(p)                       # may be Never
            elif done - hits[p] <= allowed_misses:    # may be Always: decided at the window's end
                if done >= window:
                    always.add(p)
                else:
                    still.append(p)
        active = still
    for p in active:
        if hits[p] == 0:
            reasons[frozenset(p)] = "Never"
    for p in always:
        reasons[frozenset(p)] = "Always"
    if stats is not None:
        stats.update(tested=tested, certified=certified, memos=len(memos),
                     memo_tests=sum(m.tests for m in memos.values()))
    return dict(sorted(reasons.items(), key=lambda kv: sorted(order[x] for x in kv[0])))


# ---------------------------------------------------------------------------- home
class StartState:
    """Checks of a start configuration: no collision between links the SRDF does not
    allow, and every link that moves in height at least `clearance` above the mounting
    plane (z = 0 of the base: the table or floor the robot stands on)."""

    def __init__(self, model, disabled_pairs, clearance=FLOOR_CLEARANCE, geometry=None, seed=0):
        self.model, self.clearance = model, float(clearance)
        self.checker = CollisionChecker(model, disabled_pairs)
        links = self.checker.collision_links
        self.cover = geometry if geometry is not None else LinkGeometry(model, links)
        self.links = self.cover.links
        probe = random_configurations(model, 64, np.random.default_rng(seed))
        invariant = self.cover.height_invariant(np.vstack([default_positions(model)[None], probe]))
        self.floor_links = [i for i, inv in enumerate(invariant) if not inv]

    def problems(self, q):
        """Why the configuration (model.joint_names order) is not a valid start: colliding
        link pairs and links too close to the mounting plane; [] when it is."""
        q = np.asarray(q, float)
        out = [f"{a} - {b}" for a, b in self.checker.contacts(q)]
        low = self.cover.lowest_points(q[None])[0]
        for i in self.floor_links:
            if low[i] < self.clearance:
                where = "below" if low[i] < 0 else "above"
                out.append(f"{self.links[i]} {abs(low[i]):.3f} m {where} the mounting plane "
                           f"(z = 0 of {self.model.root}; at least {self.clearance:.3f} m above is needed)")
        return out

    def valid_batch(self, qs):
        qs = np.asarray(qs, float)
        ok = ~self.checker.in_collision_batch(qs)
        if self.floor_links:
            low = self.cover.lowest_points(qs)[:, self.floor_links]
            ok &= (low >= self.clearance).all(axis=1)
        return ok


def choose_home(start_state, arm_joints, requested=None, seed=0, candidates=HOME_CANDIDATES):
    """(arm joint -> value, how): the requested configuration when it is a valid start
    (else CellSetupError naming what collides), zero when valid, otherwise the valid
    configuration nearest zero among seeded samples in growing boxes around it."""
    model = start_state.model
    names = list(model.joint_names)
    cols = [names.index(j) for j in arm_joints]
    zero = default_positions(model)
    if requested is not None:
        q = zero.copy()
        values = list(requested.values()) if isinstance(requested, dict) else list(requested)
        keys = list(requested) if isinstance(requested, dict) else list(arm_joints)
        if len(values) != len(keys) or not set(keys) <= set(arm_joints):
            raise CellSetupError(f"home: give {len(arm_joints)} values for {', '.join(arm_joints)}")
        for k, v in zip(keys, values):
            q[names.index(k)] = float(v)
        lo, hi = model.limits()
        outside = [n for n, v, a, b in zip(names, q, lo, hi) if not a - 1e-9 <= v <= b + 1e-9]
        if outside:
            raise CellSetupError(f"home: {', '.join(outside)} outside the joint limits; give values within them")
        problems = start_state.problems(q)
        if problems:
            raise CellSetupError(f"home {np.round(q[cols], 4).tolist()} is not a valid start: "
                                 f"{'; '.join(problems)}; give another --home, or none to let the generator choose")
        return dict(zip(arm_joints, q[cols].tolist())), "requested"
    if not start_state.problems(zero):
        return dict(zip(arm_joints, zero[cols].tolist())), "zero"
    rng = np.random.default_rng(seed)
    lo, hi = model.limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    best_height = -np.inf            # the highest lowest-link height among collision-free samples
    for radius in (0.25, 0.5, 1.0, 2.0, np.pi):
        qs = np.repeat(zero[None], candidates, axis=0)
        qs[:, cols] = np.clip(zero[cols] + rng.uniform(-radius, radius, (candidates, len(cols))),
                              lo[cols], hi[cols])
        ok = start_state.valid_batch(qs)
        if ok.any():
            free = qs[ok]
            best = free[np.argmin(np.linalg.norm(free[:, cols] - zero[cols], axis=1))]
            return dict(zip(arm_joints, best[cols].tolist())), "nearest valid to zero"
        if start_state.floor_links:
            free = ~start_state.checker.in_collision_batch(qs)
            if free.any():
                low = start_state.cover.lowest_points(qs[free])[:, start_state.floor_links].min(axis=1)
                best_height = max(best_height, float(low.max()))
    if np.isfinite(best_height) and best_height >= 0:
        # the same seeded samples with this clearance hold a valid start
        lower = math.floor(best_height * 1000) / 1000
        raise CellSetupError(f"no start configuration near zero keeps every moving link {start_state.clearance:.3f} m "
                             f"above the mounting plane (the best free one found keeps {best_height:.3f} m): give "
                             f"--clearance {lower:.3f}, or a free configuration with --home")
    if np.isfinite(best_height):
        raise CellSetupError(f"every collision-free configuration found near zero puts a moving link "
                             f"{-best_height:.3f} m or more below the mounting plane (z = 0 of {model.root}): give "
                             f"a configuration clear of it with --home \"Q1 ... QN\"")
    raise CellSetupError("no start configuration free of collisions was found near zero (the arm's links collide "
                         "with each other wherever sampled): give a free configuration with --home \"Q1 ... QN\"")


# ------------------------------------------------------------------------- kinematics
def kinematics_config(model, base, tip):
    """{"manipulator": solver choice} for kinematics.yaml."""
    arm = ArmKinematics(model, base, tip)
    entry = {"solver": arm.method,
             "reason": arm.reason or "OPW geometry derived from the chain and verified by FK",
             "tip_link": tip}
    if arm.method == "analytic":
        geometry = getattr(getattr(arm, "analytic", None), "geometry", None) or getattr(arm, "geometry", None)
        entry["opw_parameters"] = {k: ([round(float(x), 12) for x in v] if isinstance(v, (list, tuple))
                                       else round(float(v), 12))
                                   for k, v in geometry.parameters().items()}
    return {"manipulator": entry}


# ---------------------------------------------------------------------------- generate
def generate(model, base="base_link", tip="tool0", samples=DEFAULT_SAMPLES, seed=0,
             always_fraction=ALWAYS_FRACTION, home=None, clearance=FLOOR_CLEARANCE, details=None):
    """(Srdf, kinematics dict) of a robot model; deterministic for a given seed. The SRDF
    holds the group state `home` of the manipulator: `home` when given (arm joint -> value,
    or values in chain order; CellSetupError naming the colliding links when it is not a
    valid start), else chosen by choose_home. `details`, a dict, receives how the home was
    chosen and the seconds per step."""
    if int(samples) < 1:
        raise CellSetupError(f"samples must be at least 1, got {samples}")
    timing = {}
    t0 = time.perf_counter()
    group_list, ends = groups(model, base, tip)
    checker = CollisionChecker(model)
    timing["geometry"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    stats = {}
    reasons = classify_pairs(checker, model, int(samples), seed, always_fraction, stats)
    timing["pairs"] = time.perf_counter() - t1
    order = {name: i for i, name in enumerate(checker.collision_links)}
    disabled = []
    for pair, reason in reasons.items():
        a, b = sorted(pair, key=order.get)
        disabled.append(DisabledCollision(a, b, reason))
    t1 = time.perf_counter()
    arm_joints = model.chain(base, tip).joint_names
    start = StartState(model, disabled, clearance, None, seed)
    values, how = choose_home(start, arm_joints, home, seed)
    timing["home"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    kinematics = kinematics_config(model, base, tip)
    timing["kinematics"] = time.perf_counter() - t1
    srdf = Srdf(model.name, group_list, ends, disabled,
                comment=f"generated by lfd_task_planner.description.cell_setup: {int(samples)} samples, seed {seed}",
                group_states=[GroupState("home", "manipulator", values)])
    if details is not None:
        details.update(home=values, home_source=how, seconds=timing, sampling=stats)
    return srdf, kinematics


def generate_timed(model, **kwargs):
    """generate() and its wall-clock seconds."""
    t0 = time.perf_counter()
    srdf, kin = generate(model, **kwargs)
    return srdf, kin, time.perf_counter() - t0
