# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The architecture's rules over navprop_ros/ and test/, read with ``ast`` (support/import_graph).

Each rule is its own test and names every offending module and line. The last
tests run the checker on small synthetic packages: a clean one passes every
rule, and one violation of each rule is reported by that rule.
"""

from pathlib import Path
import textwrap

import import_graph
import pytest

pytestmark = pytest.mark.linter

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def project():
    """Parse the repository's package and tests, once for the module."""
    return import_graph.Project(ROOT)


def _report(found):
    return '\n'.join(str(v) for v in found)


def test_no_import_circle(project):
    """No circle of imports, lazy and TYPE_CHECKING imports counted."""
    found = import_graph.check_no_import_circle(project)
    assert not found, _report(found)


def test_folders_import_only_downward(project):
    """Each module imports its own folder, lower ranks and the free modules only."""
    found = import_graph.check_layers(project)
    assert not found, _report(found)


def test_core_imports_no_ros_and_rclpy_stays_in_the_ros_shell(project):
    """core/ imports no rclpy, rosbags, matplotlib, yaml; rclpy only node/, replay/live*, cli/."""
    found = import_graph.check_third_party(project)
    assert not found, _report(found)


def test_docs_state_the_layer_table():
    """docs/architecture.md holds the checker's layer table verbatim."""
    table = import_graph.layer_table()
    doc = (ROOT / 'docs' / 'architecture.md').read_text()
    assert table in doc, ('docs/architecture.md does not hold the layer table of '
                          'test/support/import_graph.py; paste the output of '
                          f'`python test/support/import_graph.py`:\n{table}')


def test_no_private_name_crosses_a_module(project):
    """No module of the package or the tests takes another module's ``_name``."""
    found = import_graph.check_no_private_imports(project)
    assert not found, _report(found)


def test_rclpy_private_api_in_one_module(project):
    """The private API of rclpy (rclpy._*, take_message, ...) is used in rclpy_private only."""
    found = import_graph.check_rclpy_private_api(project)
    assert not found, _report(found)


def test_no_check_for_a_subclass(project):
    """No ``type(self).attr is ...`` in the package."""
    found = import_graph.check_no_type_self_is(project)
    assert not found, _report(found)


# ---------------------------------------------------------------- the checker itself

CLEAN = {
    'navprop_ros/__init__.py': "__version__ = '0'\n",
    'navprop_ros/core/__init__.py': '',
    'navprop_ros/core/errors.py': 'class CoreError(Exception):\n    pass\n',
    'navprop_ros/core/frames/__init__.py': '',
    'navprop_ros/core/frames/earth.py': 'from navprop_ros.core import errors\nRADIUS = 1\n',
    'navprop_ros/core/statistics/__init__.py': '',
    'navprop_ros/core/statistics/probability.py':
        'from navprop_ros.core.frames.earth import RADIUS\n',
    'navprop_ros/core/models/__init__.py': 'from .model import Model\n__all__ = ["Model"]\n',
    'navprop_ros/core/models/model.py': '''
        from typing import TYPE_CHECKING
        import numpy
        from navprop_ros import __version__
        from ..frames import earth
        if TYPE_CHECKING:
            from navprop_ros.core.statistics import probability


        class Model:
            def go(self):
                import navprop_ros.core.errors as errs
                return type(self) is Model, earth.RADIUS, errs.CoreError, numpy, __version__
        ''',
    'navprop_ros/core/engine/__init__.py': '',
    'navprop_ros/core/engine/budget.py': 'from navprop_ros.core.models import Model\n',
    'navprop_ros/data/__init__.py': '',
    'navprop_ros/node/__init__.py': '',
    'navprop_ros/node/rclpy_private.py': '''
        from rclpy._rclpy_pybind11 import RCLError


        def take(sub, node):
            return sub.handle.take_message(sub.msg_type, True), node._parameter_overrides
        ''',
    'navprop_ros/node/navprop_node.py': '''
        import rclpy
        from navprop_ros.node import rclpy_private
        from navprop_ros.core.engine.budget import Model
        from navprop_ros.data import __doc__ as data_doc


        class _Health:
            pass
        ''',
    'navprop_ros/replay/__init__.py': '',
    'navprop_ros/replay/live.py': 'import rclpy.node\n',
    'test/support/helper.py': 'def _private():\n    pass\n\n\ndef public():\n    pass\n',
    'test/node/test_node.py': '''
        import helper
        from navprop_ros.node import navprop_node


        def test_it():
            assert navprop_node.__name__ and helper.public
        ''',
}

# rule -> files added to (or replacing files of) the clean package, and what the report says
BROKEN = {
    'check_no_import_circle': (
        {'navprop_ros/core/sensors/__init__.py': '',
         'navprop_ros/core/sensors/a.py': 'def f():\n    from navprop_ros.core.sensors import b\n',
         'navprop_ros/core/sensors/b.py': '''
             from typing import TYPE_CHECKING
             if TYPE_CHECKING:
                 from navprop_ros.core.sensors.a import f
             '''},
        'import circle: navprop_ros.core.sensors.a (navprop_ros/core/sensors/a.py:2)'),
    'check_layers': (
        {'navprop_ros/core/engine/budget.py': 'from navprop_ros.node import navprop_node\n'},
        'navprop_ros/core/engine/budget.py:1: navprop_ros.core.engine.budget: core.engine imports '
        'node, a higher layer'),
    'check_third_party': (
        {'navprop_ros/core/frames/earth.py': 'import yaml\n',
         'navprop_ros/replay/outputs.py': 'from rclpy.node import Node\n'},
        'navprop_ros/replay/outputs.py:1: navprop_ros.replay.outputs imports rclpy'),
    'check_no_private_imports': (
        {'test/node/test_node.py': 'from navprop_ros.node.navprop_node import _Health\n',
         'test/node/test_other.py': 'import helper\n\n\nhelper._private()\n'},
        'test/node/test_other.py:4: node.test_other uses a private name: helper._private'),
    'check_rclpy_private_api': (
        {'navprop_ros/replay/live.py': 'import rclpy\n\n\ndef f(h):\n    h.take_message(1)\n'},
        'navprop_ros/replay/live.py:5: navprop_ros.replay.live uses rclpy\'s private API '
        '(.take_message)'),
    'check_no_type_self_is': (
        {'navprop_ros/core/models/report.py': '''
             class A:
                 def f(self):
                     return A.f is not type(self).f
             '''},
        'navprop_ros/core/models/report.py:3: navprop_ros.core.models.report: type(self).f is'),
}


def _write(root, files):
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip('\n'))
    return import_graph.Project(root)


def test_checker_passes_a_clean_package(tmp_path):
    """Lazy, relative, TYPE_CHECKING and allowed imports, and rclpy_private, break no rule."""
    project = _write(tmp_path, CLEAN)
    for check in import_graph.CHECKS:
        assert not check(project), (check.__name__, _report(check(project)))


@pytest.mark.parametrize('rule', sorted(BROKEN))
def test_checker_reports_each_rule(tmp_path, rule):
    """One violation of each rule is reported by that rule, with its file, line and module."""
    added, expected = BROKEN[rule]
    project = _write(tmp_path, {**CLEAN, **added})
    found = _report(getattr(import_graph, rule)(project))
    assert expected in found, found


def test_checker_reports_every_rule_in_one_package(tmp_path):
    """All the violations above in one package: each rule still reports its own."""
    broken = dict(CLEAN)
    for added, _ in BROKEN.values():
        assert not set(added) & (set(broken) - set(CLEAN)), 'the cases must not overlap'
        broken.update(added)
    project = _write(tmp_path, broken)
    for rule, (_, expected) in BROKEN.items():
        found = _report(getattr(import_graph, rule)(project))
        assert expected in found, (rule, found)
    assert {rule for rule, _ in BROKEN.items()} == {c.__name__ for c in import_graph.CHECKS}


def test_checker_reports_the_second_private_form(tmp_path):
    """``from module import _name`` is reported as well as ``module._name``."""
    project = _write(tmp_path, {**CLEAN, **BROKEN['check_no_private_imports'][0]})
    found = _report(import_graph.check_no_private_imports(project))
    assert ('test/node/test_node.py:1: node.test_node uses a private name: '
            'from navprop_ros.node.navprop_node import _Health') in found, found


def test_checker_reports_same_rank_and_core_imports(tmp_path):
    """core/ importing yaml, and engine importing truth (one rank), are reported."""
    project = _write(tmp_path, {
        **CLEAN, 'navprop_ros/core/frames/earth.py': 'import yaml\n',
        'navprop_ros/core/truth/__init__.py': '',
        'navprop_ros/core/truth/strapdown.py': 'from navprop_ros.core.engine import budget\n'})
    assert 'navprop_ros.core.frames.earth imports yaml' in _report(
        import_graph.check_third_party(project))
    assert 'core.truth imports core.engine (same rank' in _report(
        import_graph.check_layers(project))


# a file of the clean package replaced or added, the rule, and what its report says
OTHER_FORMS = {
    'monkeypatch.setattr(module, "_x")': (
        {'test/node/test_other.py': '''
             from navprop_ros.node import navprop_node


             def test_it(monkeypatch):
                 monkeypatch.setattr(navprop_node, '_Health', object)
             '''},
        'check_no_private_imports',
        "test/node/test_other.py:5: node.test_other uses a private name: "
        "setattr(navprop_node, '_Health')"),
    'setattr("pkg.module._x")': (
        {'test/node/test_other.py':
            "def test_it(monkeypatch):\n"
            "    monkeypatch.setattr('navprop_ros.node.navprop_node._Health', 1)\n"},
        'check_no_private_imports',
        "setattr('navprop_ros.node.navprop_node._Health')"),
    'rclpy.impl': (
        {'navprop_ros/node/navprop_node.py':
            'from rclpy.impl.implementation_singleton import rclpy_implementation\n'},
        'check_rclpy_private_api',
        'navprop_ros/node/navprop_node.py:1: navprop_ros.node.navprop_node uses rclpy\'s '
        'private API (from rclpy.impl.implementation_singleton import rclpy_implementation)'),
    'self.__class__': (
        {'navprop_ros/core/models/report.py':
            'class A:\n    def f(self):\n        return self.__class__.f is A.f\n'},
        'check_no_type_self_is',
        'navprop_ros/core/models/report.py:3: navprop_ros.core.models.report: type(self).f is'),
    'a folder outside the table': (
        {'navprop_ros/extras/__init__.py': ''},
        'check_layers',
        'navprop_ros/extras/__init__.py:1: navprop_ros.extras is in no folder of the layer '
        'table'),
}


@pytest.mark.parametrize('form', sorted(OTHER_FORMS))
def test_checker_reports_other_forms(tmp_path, form):
    """The string forms of a private name, rclpy.impl, ``self.__class__``, a new folder."""
    added, rule, expected = OTHER_FORMS[form]
    project = _write(tmp_path, {**CLEAN, **added})
    found = _report(getattr(import_graph, rule)(project))
    assert expected in found, found


def test_test_files_have_unique_basenames():
    """Each test file has its own basename: colcon test collects test/ without packages."""
    names = [path.name for path in (ROOT / 'test').rglob('test_*.py')]
    assert sorted(n for n in set(names) if names.count(n) > 1) == []
