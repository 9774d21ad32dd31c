"""The loopback guard and the domain leases (no ROS traffic needed)."""
import os
import shutil
import warnings

import pytest

from delta_ros.dds import ALLOW_ENV, PROFILE_ENV, DdsConfigError, ensure_loopback, profile_path
from delta_ros.domain import candidate_domains, lease_domain


def test_unset_profile_is_set_to_the_packaged_loopback_profile():
    env = {}
    assert ensure_loopback(env) == profile_path()
    assert env[PROFILE_ENV] == str(profile_path())
    assert "127.0.0.1" in profile_path().read_text()


def test_a_foreign_profile_is_refused_and_an_identical_copy_accepted(tmp_path):
    other = tmp_path / "other.xml"
    other.write_text("<profiles/>")
    with pytest.raises(DdsConfigError, match="not the loopback profile"):
        ensure_loopback({PROFILE_ENV: str(other)})
    copy = tmp_path / "copy.xml"
    shutil.copy(profile_path(), copy)
    assert ensure_loopback({PROFILE_ENV: str(copy)}) == copy


def test_another_rmw_is_refused_unless_allowed_then_warned(tmp_path):
    with pytest.raises(DdsConfigError, match="RMW_IMPLEMENTATION"):
        ensure_loopback({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ensure_loopback({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", ALLOW_ENV: "1"})
    assert any("traffic may leave" in str(x.message) for x in w)


def test_the_test_process_itself_runs_on_the_loopback_profile():
    assert os.path.realpath(os.environ[PROFILE_ENV]) == str(profile_path())


def test_leased_domains_are_distinct_valid_and_reusable_after_release(tmp_path):
    a = lease_domain("x", tmp_path)
    b = lease_domain("x", tmp_path)         # same seed: must still differ
    assert a.domain_id != b.domain_id
    assert {a.domain_id, b.domain_id} <= set(candidate_domains())
    assert all(0 <= d <= 101 or 215 <= d <= 232 for d in candidate_domains())
    d = a.domain_id
    a.release()
    c = lease_domain("x", tmp_path)          # the freed one is the first candidate again
    assert c.domain_id == d
    b.release()
    c.release()


def test_every_test_gets_its_own_domain_in_the_environment(ros_domain):
    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain)


def test_many_participants_on_one_host_all_discover_each_other(ros_domain):
    """Loopback discovery goes by unicast to guessed ports; each participant of a host takes the next
    pair.  Fast DDS guesses 4 by default, so the 6th and 7th participant of a domain (a two-robot run
    has more than ten) never met: the profile raises the range.  Nine participants here."""
    import time

    import rclpy
    from rclpy.context import Context

    ctxs, nodes = [], []
    try:
        for i in range(9):
            ctx = Context()
            rclpy.init(context=ctx, domain_id=ros_domain, args=[])
            ctxs.append(ctx)
            nodes.append(rclpy.create_node(f"peer{i}", context=ctx))
        want = {f"peer{i}" for i in range(9)}
        deadline = time.monotonic() + 20.0
        seen = {}
        while time.monotonic() < deadline:
            seen = {n.get_name(): set(n.get_node_names()) for n in nodes[-3:]}
            if all(want <= s for s in seen.values()):
                break
            time.sleep(0.2)
        missing = {k: sorted(want - v) for k, v in seen.items() if not want <= v}
        assert not missing, f"participants that never discovered each other: {missing}"
    finally:
        for n in nodes:
            n.destroy_node()
        for c in ctxs:
            rclpy.shutdown(context=c)
