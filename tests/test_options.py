"""caher.options, the one parser of caher-sweep's, caher-sweep decide's, caher-tune's and caher-demos' key=value
command lines: defaults, refusals in one line (the word, the closest key, the valid keys), typed values, a
subcommand's keys and dotted overrides passed through."""

import pytest

from caher import options
from caher.options import OptionError

pytestmark = pytest.mark.fast

KEYS = {"profile": "quick", "jobs": "0", "dry_run": "false", "data_dir": None}


def refused(*args, **kwargs) -> str:
    """The message of the OptionError that ``options.parse(*args, **kwargs)`` raises, checked to be one line."""
    with pytest.raises(OptionError) as e:
        options.parse(*args, **kwargs)
    assert "\n" not in str(e.value)
    return str(e.value)


def test_a_known_key_sets_its_value_and_the_rest_keep_their_defaults():
    cmd, opts, overrides = options.parse(["jobs=2", "profile=smoke", "jobs=3"], KEYS)
    assert (cmd, overrides) == (None, [])
    assert opts == {"profile": "smoke", "jobs": "3", "dry_run": "false", "data_dir": None}  # the last word wins
    assert KEYS["jobs"] == "0"  # the table is not changed
    assert options.parse(["data_dir="], KEYS)[1]["data_dir"] == ""


def test_an_unknown_key_with_a_close_one_names_it_and_the_valid_keys():
    msg = refused(["profil=smoke"], KEYS)
    assert msg == ("unknown option 'profil' (did you mean profile?): valid keys are profile, jobs, dry_run, "
                   "data_dir")
    assert refused(["profil=smoke"], KEYS, more="x --help says more").endswith(" (x --help says more)")


def test_an_unknown_key_with_no_close_one_lists_the_valid_keys():
    assert refused(["colour=red"], KEYS) == "unknown option 'colour': valid keys are profile, jobs, dry_run, data_dir"
    assert refused(["profile"], KEYS) == "'profile' is not key=value: valid keys are profile, jobs, dry_run, data_dir"
    assert refused(["=3"], KEYS).startswith("'=3' is not key=value")


def test_dotted_keys_pass_through_as_overrides_in_order_only_when_asked():
    argv = ["train.epochs=3", "jobs=2", "+agent.x=1"]
    cmd, opts, overrides = options.parse(argv, KEYS, dotted=True)
    assert overrides == ["train.epochs=3", "+agent.x=1"] and opts["jobs"] == "2"
    assert refused(argv, KEYS).startswith("unknown option 'train.epochs'")
    msg = refused(["jbos=2"], KEYS, dotted=True)  # no dot: an unknown key still
    assert msg.startswith("unknown option 'jbos' (did you mean jobs?)") and "or a dotted caher-train override" in msg
    assert refused(["train.epochs"], KEYS, dotted=True).startswith("'train.epochs' is not key=value")


COMMANDS = {None: {"task": "push"}, "info": {"path": None}, "export-minari": {"path": None, "id": None}}


def test_a_subcommand_reads_its_own_keys():
    assert options.parse(["info", "path=x.npz"], commands=COMMANDS) == ("info", {"path": "x.npz"}, [])
    assert options.parse(["task=reach"], commands=COMMANDS) == (None, {"task": "reach"}, [])
    msg = refused(["info", "task=push"], commands=COMMANDS, name="caher-demos")
    assert msg == "unknown option 'task' for `caher-demos info`: valid keys are path"
    msg = refused(["inf", "path=x"], commands=COMMANDS, name="caher-demos")
    assert msg == ("unknown command 'inf' for caher-demos (did you mean info?): use one of info, export-minari, "
                   "or `caher-demos key=value ...`")


def test_help_is_asked_by_any_of_its_words():
    assert all(options.wants_help(["table1", w]) for w in ("-h", "--help", "help"))
    assert not options.wants_help(["table1", "study=help", "--helpful"])


@pytest.mark.parametrize("value, want", [("2", 2), ("0", 0), (5, 5)])
def test_a_whole_number(value, want):
    assert options.whole("jobs", value) == want


@pytest.mark.parametrize("value", ["two", "-1", "1.5", None, ""])
def test_not_a_whole_number_at_least_low_is_refused_naming_key_value_and_an_example(value):
    with pytest.raises(OptionError) as e:
        options.whole("jobs", value, 0, "jobs=2")
    assert str(e.value) == f"jobs={value}: use a whole number >= 0, e.g. jobs=2"
    with pytest.raises(OptionError, match=r"^seed=0: use a whole number >= 1$"):
        options.whole("seed", "0", 1)


def test_a_number():
    assert options.number("budget_h", "1.5") == 1.5
    with pytest.raises(OptionError, match=r"^budget_h=lots: use a number, e\.g\. budget_h=12$"):
        options.number("budget_h", "lots", "budget_h=12")


@pytest.mark.parametrize("value, want", [("true", True), ("Yes", True), ("1", True), ("on", True),
                                         ("false", False), ("NO", False), ("0", False), ("off", False)])
def test_a_yes_no_value(value, want):
    assert options.boolean("dry_run", value) is want


def test_a_yes_no_value_that_is_neither_is_refused_with_the_closest():
    with pytest.raises(OptionError, match=r"^dry_run=ture: use true or false \(did you mean true\?\)$"):
        options.boolean("dry_run", "ture")
    with pytest.raises(OptionError, match=r"^probe=maybe: use true or false$"):
        options.boolean("probe", "maybe")


def test_a_choice_and_some_of_a_list():
    assert options.choice("device", "cuda", ("cpu", "cuda")) == "cuda"
    assert options.choice("device", None, ("cpu", "cuda")) is None  # not given
    with pytest.raises(OptionError, match=r"^launcher=loca: use one of local, slurm \(did you mean local\?\)$"):
        options.choice("launcher", "loca", ("local", "slurm"))
    assert options.some_of("tasks", "push,,reach", ("push", "reach")) == ["push", "reach"]
    with pytest.raises(OptionError, match=r"^counts=2000,300: 300 is not one of 200, 2000 \(did you mean 200\?\)$"):
        options.some_of("counts", "2000,300", ("200", "2000"))


def test_did_you_mean():
    assert options.did_you_mean("tabel1", ["table1", "table2"]) == " (did you mean table1?)"
    assert options.did_you_mean(21, [20000]) == ""
