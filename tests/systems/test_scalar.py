"""``sgo_drake.scalar``: one law for every scalar type, and the one Linearize workaround.

:func:`~sgo_drake.scalar.carrying` gives a constant picked by a law (a limit, a zero
branch, a routed constant input) its source's AutoDiffXd derivative layout. The first test
shows the Drake behaviour that needs it: ``Linearize`` of a system whose output has empty
derivatives kills the interpreter (SIGSEGV). When that test fails, the installed Drake no
longer crashes, and ``carrying`` (with ``_like`` and the PhaseSupervisor's use) can go.
"""

import signal
import subprocess
import sys
import textwrap

import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable

from sgo_drake.scalar import carrying, clip, ite, smax

SCRIPT = textwrap.dedent("""
    import sys
    from pydrake.systems.framework import LeafSystem_
    from pydrake.systems.primitives import Linearize
    from pydrake.systems.scalar_conversion import TemplateSystem
    from sgo_drake.scalar import carrying

    CARRY = sys.argv[1] == "carrying"

    @TemplateSystem.define("Limit_")
    def Limit_(T):
        class Impl(LeafSystem_[T]):
            def _construct(self, converter=None):
                LeafSystem_[T].__init__(self, converter=converter)
                self.u = self.DeclareVectorInputPort("u", 1)
                self.DeclareVectorOutputPort("y", 1, self._calc)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, converter=converter)

            def _calc(self, context, output):  # the law sits at its limit 2.0
                u = self.u.Eval(context)[0]
                output.SetAtIndex(0, carrying(2.0, u) if CARRY else 2.0)
        return Impl

    system = Limit_[None]()
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, [5.0])
    print("D =", Linearize(system, context).D().tolist())
""")


def _run(mode):
    return subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True,
                          text=True, timeout=120)


def test_drake_linearize_crashes_on_an_output_with_empty_derivatives_and_carrying_fixes_it():
    bare = _run("bare")
    assert bare.returncode == -signal.SIGSEGV and "D =" not in bare.stdout
    carried = _run("carrying")
    assert carried.returncode == 0 and "D = [[0.0]]" in carried.stdout, carried.stderr


def test_carrying_keeps_the_value_and_takes_the_source_layout():
    source = AutoDiffXd(3.0, [1.0, 2.0])
    got = carrying(2.0, source)
    assert got.value() == 2.0 and list(got.derivatives()) == [0.0, 0.0]
    assert carrying(2.0, 3.0) == 2.0 and isinstance(carrying(2.0, 3.0), float)
    x = Variable("x")
    assert float(carrying(2.0, Expression(x)).Evaluate()) == 2.0  # an exact 2, no x


@pytest.mark.parametrize("law", [lambda u: clip(u, -1.0, 1.0), lambda u: smax(u, 1.0),
                                 lambda u: ite(u > 10.0, u, 1.0)])
def test_a_law_that_picks_a_constant_still_carries_derivatives(law):
    got = law(AutoDiffXd(-5.0, [1.0, 0.0]))  # each law picks its constant at u = -5
    assert isinstance(got, AutoDiffXd) and got.derivatives().size == 2
    assert list(got.derivatives()) == [0.0, 0.0]


DEFINE_COUNT_SCRIPT = textwrap.dedent("""
    import pkgutil, importlib
    import pydrake.systems.scalar_conversion as sc
    calls = []
    original = sc._get_module_from_stack
    sc._get_module_from_stack = lambda *a: calls.append(1) or original(*a)
    import sgo_drake.systems
    names = [m.name for m in pkgutil.iter_modules(sgo_drake.systems.__path__)]
    for name in names:
        importlib.import_module("sgo_drake.systems." + name)
    from sgo_drake.systems.motor_drum import MotorDrum_
    assert MotorDrum_._scope is importlib.import_module("sgo_drake.systems.motor_drum")
    print(len(names), len(calls))
""")


def test_the_systems_templates_are_defined_with_their_module_as_scope():
    """``template_system`` passes ``scope``: pydrake's ``TemplateSystem.define`` then does
    not search the call stack (``inspect.stack()``, about 40 ms a system during import)."""
    out = subprocess.run([sys.executable, "-c", DEFINE_COUNT_SCRIPT], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    modules, stack_searches = map(int, out.stdout.split())
    assert modules >= 15 and stack_searches == 0


INSTANTIATE_COUNT_SCRIPT = textwrap.dedent("""
    import pydrake.common.cpp_template as cpp_template
    from pydrake.autodiffutils import AutoDiffXd
    from pydrake.symbolic import Expression
    from pydrake.systems.scalar_conversion import TemplateSystem
    from sgo_drake.systems.motor_drum import MotorDrum_
    original = cpp_template._get_module_from_stack
    calls = []

    def counting(frame=2):  # one frame deeper than pydrake's: ask for one more
        calls.append(1)
        return original(frame + 1)

    cpp_template._get_module_from_stack = counting
    drum = MotorDrum_[float]()
    drum.ToAutoDiffXd(), drum.ToSymbolic()
    print(len(calls))
    assert cpp_template._get_module_from_stack is counting  # ours restored pydrake's

    @TemplateSystem.define("Reference_")  # pydrake's own: the scope its methods get
    def Reference_(T):
        class Impl(MotorDrum_[T]):
            def _construct(self, converter=None):
                MotorDrum_[T].__init__(self, converter=converter)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, converter=converter)
        return Impl

    expected = Reference_[Expression].ToScalarType._scope
    assert MotorDrum_[Expression].ToScalarType._scope is expected, expected
    assert MotorDrum_[AutoDiffXd].ToAutoDiffXd.__module__ == \\
        Reference_[AutoDiffXd].ToAutoDiffXd.__module__
""")


def test_instantiating_a_system_for_autodiff_and_expression_searches_no_stack():
    """pydrake's ``_on_add`` makes two ``TemplateMethod`` objects that search the stack for a
    module (20-60 ms each deep in a run: 72 of them cost about 1.5 s of ``reproduce``);
    ours read the caller's frame, give the methods the same scope, and restore pydrake."""
    out = subprocess.run([sys.executable, "-c", INSTANTIATE_COUNT_SCRIPT],
                         capture_output=True, text=True, timeout=120)
    assert int(out.stdout.split()[0]) == 0, out.stdout
    assert out.returncode == 0, out.stderr

