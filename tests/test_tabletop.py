import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import minilib.envs  # noqa: F401  (registers the environments)
from minilib.envs import Tabletop2D, Tabletop3D
from minilib.envs.tabletop import (
    BORDER,
    GRASP,
    HELD_OUT_OBJECTS,
    KNOCK_DISTANCE,
    OBJECT_SETS,
    PUSH,
    PUSH_DISTANCE,
    PUSHER_RADIUS,
    TRAINING_OBJECTS,
    WALL_HEIGHT,
    decode_action,
    effector_sweep,
    encode_action,
    height_level,
    pixel_to_table,
    segment_distance,
    table_to_pixel,
)

ENVS = {"2d": Tabletop2D, "3d": Tabletop3D}
IDS = {"2d": "minilib/Tabletop2D-v0", "3d": "minilib/Tabletop3D-v0"}
R, SIZE = 8, 64


@pytest.fixture(scope="module", params=sorted(ENVS))
def env(request):
    env = ENVS[request.param](size=SIZE, rotations=R, n_objects=3, max_steps=1000)
    yield env
    env.close()


def act(env, primitive, rotation, pixel):
    return env.step(encode_action(primitive, rotation, *pixel, env.rotations, env.size))


def centre_pixel(env, i=0):
    return table_to_pixel(env.poses()[i, :2], env.size)


def empty_pixel(env, primitive, rotation):
    """A pixel from which the primitive sweeps at least 0.05 clear of every object's bounding circle."""
    radii = np.array([shape.radius for shape in env.objects])
    for y in range(4, env.size - 4, 3):
        for x in range(4, env.size - 4, 3):
            a, b, r = effector_sweep(primitive, pixel_to_table(y, x, env.size), rotation * 2 * np.pi / env.rotations)
            if np.all(segment_distance(env.poses()[:, :2], a, b) > radii + r + 0.05):
                return y, x
    raise AssertionError("no empty pixel")


def push_from_behind(env, rotation, i=0):
    """The pixel from which a push along `rotation` starts just behind object i."""
    u = np.array([np.cos(rotation * 2 * np.pi / env.rotations), np.sin(rotation * 2 * np.pi / env.rotations)])
    centre = env.poses()[i, :2]
    back = (env.polygons()[i] - centre) @ -u
    return table_to_pixel(centre - (back.max() + PUSHER_RADIUS + 1.5 / env.size) * u, env.size)


@pytest.mark.parametrize("name", sorted(ENVS))
def test_registered_env_passes_check_env(name):
    env = gym.make(IDS[name], render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_observation_is_rgb_and_height_from_above(env):
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, SIZE, SIZE) and obs.dtype == np.uint8 and env.observation_space.contains(obs)
    assert env.action_space.n == 2 * R * SIZE * SIZE and len(info["objects"]) == 3
    assert obs[3, SIZE // 2, 0] == height_level(WALL_HEIGHT) and obs[3, SIZE // 2, int(BORDER * SIZE) + 1] in (0, 1)
    for i, shape in enumerate(env.objects):
        y, x = centre_pixel(env, i)
        assert abs(int(obs[3, y, x]) - height_level(shape.height)) <= 2
        assert np.abs(obs[:3, y, x].astype(int) - shape.rgb).max() <= 8
    env.render_mode = "rgb_array"
    assert np.array_equal(env.render(), obs[:3].transpose(1, 2, 0))
    env.render_mode = None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_push_and_grasp_at_an_object_centre_interact(env, seed):
    for rotation in (0, 3, 5):
        for primitive in (PUSH, GRASP):
            env.reset(seed=seed)
            _, reward, terminated, _, info = act(env, primitive, rotation, centre_pixel(env))
            assert info["interaction"] and reward == 0.0 and not terminated
            assert info["primitive"] == ("push", "grasp")[primitive] and info["rotation"] == rotation


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_primitives_far_from_every_object_touch_and_change_nothing(env, seed):
    obs, _ = env.reset(seed=seed)
    for primitive, rotation in ((PUSH, 0), (PUSH, 5), (GRASP, 2)):
        pixel = empty_pixel(env, primitive, rotation)
        next_obs, _, _, _, info = act(env, primitive, rotation, pixel)
        assert not info["interaction"] and not info["grasped"] and info["moved"] == 0.0 and info["pixel"] == pixel
        assert np.array_equal(next_obs, obs)


def test_a_pushed_object_moves_and_the_pusher_leaves_no_trace(env):
    for rotation in range(0, R, 3):
        obs, _ = env.reset(seed=4, options={"objects": ["square"], "poses": [(0.5, 0.5, 0.3)]})
        start = push_from_behind(env, rotation)
        next_obs, _, _, _, info = act(env, PUSH, rotation, start)
        assert info["interaction"] and 0.02 < info["moved"] < PUSH_DISTANCE + 0.02
        assert (next_obs != obs).any(axis=0).sum() > 10
        assert np.array_equal(next_obs[:, start[0], start[1]], obs[:, start[0], start[1]])


def test_grasp_catches_an_object_across_the_fingers_and_lands_on_one_along_them(env):
    env.reset(seed=0, options={"objects": ["long_bar"], "poses": [(0.5, 0.5, 0.0)]})
    _, _, _, _, info = act(env, GRASP, R // 4, centre_pixel(env))  # fingers close along y, across the 0.04 bar
    assert info["interaction"] and info["grasped"]
    assert np.abs(env.poses()[0, :2] - 0.5).max() < 0.02
    obs, _ = env.reset(seed=0, options={"objects": ["long_bar"], "poses": [(0.5, 0.5, 0.0)]})
    next_obs, _, _, _, info = act(env, GRASP, 0, centre_pixel(env))  # the fingers come down on the 0.2 bar
    assert info["interaction"] and not info["grasped"]
    assert info["moved"] == pytest.approx(KNOCK_DISTANCE, abs=1e-6) and not np.array_equal(next_obs, obs)  # knocked aside


@pytest.mark.parametrize("shape", ["square", "disc", "octagon"])
def test_an_object_pushed_off_the_table_is_put_back(env, shape):
    right = max(x for x, _ in env.by_name[shape].vertices)
    poses = [(1 - BORDER - right - 0.005, 0.5, 0.0), (0.2, 0.2, 0.0)]  # against the right rim; a disc elsewhere
    env.reset(seed=0, options={"objects": [shape, "big_disc"], "poses": poses})
    start = push_from_behind(env, 0)
    _, _, _, _, info = act(env, PUSH, 0, start)
    assert info["interaction"] and info["respawned"] == (shape,)
    x, y, _ = env.poses()[0]
    radius = env.objects[0].radius
    assert BORDER + radius < x < 1 - BORDER - radius and BORDER + radius < y < 1 - BORDER - radius
    assert np.linalg.norm(env.poses()[0, :2] - env.poses()[1, :2]) > radius + env.objects[1].radius


def test_same_seed_same_episode_and_truncation_after_max_steps(env):
    env.max_steps = 3
    env.reset(seed=7)
    actions = [encode_action(i % 2, 3 * i, *push_from_behind(env, 3 * i, i), R, SIZE) for i in range(3)]
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        steps = [env.step(a) for a in actions]
        runs.append([obs] + [s[0] for s in steps])
        assert [s[3] for s in steps] == [False, False, True] and not any(s[2] for s in steps)
    env.max_steps = 1000
    assert all(np.array_equal(a, b) for a, b in zip(*runs))
    assert not np.array_equal(env.reset(seed=8)[0], runs[0][0])


def test_encode_decode_round_trip_in_score_map_order():
    rng = np.random.default_rng(0)
    scores = np.arange(2 * R * SIZE * SIZE).reshape(2 * R, SIZE, SIZE)
    for index in rng.integers(scores.size, size=500):
        primitive, rotation, y, x = decode_action(int(index), R, SIZE)
        assert scores[primitive * R + rotation, y, x] == index
        assert encode_action(primitive, rotation, y, x, R, SIZE) == index
    assert decode_action(scores.size - 1, R, SIZE) == (1, R - 1, SIZE - 1, SIZE - 1)
    with pytest.raises(ValueError, match=r"rotation must lie in \[0, 7\]"):
        encode_action(0, R, 0, 0, R, SIZE)
    with pytest.raises(ValueError, match=r"Discrete\(65536\)"):
        decode_action(scores.size, R, SIZE)


def test_twenty_training_and_ten_held_out_shapes_disjoint_convex_and_distinct():
    assert len(TRAINING_OBJECTS) == 20 and len(HELD_OUT_OBJECTS) == 10 and set(OBJECT_SETS) == {"train", "held_out"}
    shapes = TRAINING_OBJECTS + HELD_OUT_OBJECTS
    assert len({s.name for s in shapes}) == 30 and len({s.vertices for s in shapes}) == 30
    for shape in shapes:
        v = np.array(shape.vertices)
        e = np.roll(v, -1, axis=0) - v
        turns = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        assert np.all(turns > 0), shape.name
        assert 0.07 < np.linalg.norm(v[:, None] - v[None], axis=2).max() < 0.21 and 0.0 < shape.height < 0.1
    held_out = Tabletop2D(n_objects=3, object_set="held_out")
    drawn = {name for seed in range(10) for name in held_out.reset(seed=seed)[1]["objects"]}
    assert drawn <= {s.name for s in HELD_OUT_OBJECTS}


@pytest.mark.parametrize("name", sorted(ENVS))
def test_bad_arguments_name_the_valid_choices(name):
    cls = ENVS[name]
    with pytest.raises(ValueError, match="train, held_out"):
        cls(object_set="test")
    with pytest.raises(ValueError, match="at least 32"):
        cls(size=16)
    with pytest.raises(ValueError, match=r"\[1, 6\]"):
        cls(n_objects=7)
    with pytest.raises(ValueError, match="rgb_array"):
        cls(render_mode="human")
    with pytest.raises(ValueError, match="rotations must be at least 1"):
        cls(rotations=0)
    with pytest.raises(ValueError, match="camera_noise must be a standard deviation of 0 or more"):
        cls(size=32, camera_noise=-1.0)
    with pytest.raises(ValueError, match=r"camera_shift must lie in \[0, 7\] pixels for a 32-pixel image, got 8"):
        cls(size=32, camera_shift=8)


@pytest.mark.parametrize("name", sorted(ENVS))
def test_a_noisy_camera_adds_fresh_noise_of_its_size_and_leaves_the_tables_as_they_were(name):
    clean, noisy = ENVS[name](size=32, rotations=4), ENVS[name](size=32, rotations=4, camera_noise=8.0)
    first, _ = clean.reset(seed=5)
    seen, info = noisy.reset(seed=5)
    assert np.array_equal(info["poses"], clean.poses())  # the camera's draws do not move the tables' layouts
    step = encode_action(PUSH, 0, *empty_pixel(noisy, PUSH, 0), 4, 32)  # touches nothing: only the noise differs
    again, *_ = noisy.step(step)
    rgb = (seen.astype(float) - first)[:3]  # the colour channels: far from 0 and 255, so hardly clipped
    assert rgb.mean() == pytest.approx(0.0, abs=0.5) and rgb.std() == pytest.approx(8.0, rel=0.1)
    assert not np.array_equal(again, seen)  # fresh noise in every image
    replay = ENVS[name](size=32, rotations=4, camera_noise=8.0)
    assert np.array_equal(replay.reset(seed=5)[0], seen)  # from the seed
    for env in (clean, noisy, replay):
        env.close()


def test_a_shaken_camera_moves_the_whole_image_by_whole_pixels_within_its_bound():
    still, shaken = Tabletop2D(size=32, rotations=4), Tabletop2D(size=32, rotations=4, camera_shift=2)
    image, _ = still.reset(seed=1)
    shifts = set()
    for seed in range(30):
        still_image, _ = still.reset(seed=seed)
        moved, _ = shaken.reset(seed=seed)
        inner = still_image[:, 2:-2, 2:-2]
        found = [
            (dy, dx)
            for dy in range(-2, 3)
            for dx in range(-2, 3)
            if np.array_equal(moved[:, 2 + dy : 30 + dy, 2 + dx : 30 + dx], inner)
        ]
        assert found, "the shaken image is not the still one moved by at most 2 pixels"
        shifts.add(found[0])
    assert len(shifts) > 5  # it moves, and not always the same way


def test_bad_actions_and_options_name_the_valid_choices(env):
    with pytest.raises(ValueError, match="long_bar"):
        env.reset(seed=0, options={"objects": ["teapot"]})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"Discrete\(65536\)"):
        env.step(2 * R * SIZE * SIZE)
    with pytest.raises(ValueError, match=r"Discrete\(65536\)"):
        env.step(-1)
