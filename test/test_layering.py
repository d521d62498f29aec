"""The layers: what reading a config imports, and that the core never imports rclpy."""

import ast
import pathlib
import subprocess
import sys

import raed_ros

PACKAGE = pathlib.Path(raed_ros.__file__).parent
ROOT = PACKAGE.parent
CORE_PACKAGES = ('cell', 'models', 'aurora', 'experiment')
CORE_MODULES = ('run_config', 'search_config', 'config', 'paper', 'lazy')


def fresh(code):
    """Run ``code`` in a new interpreter (nothing imported yet); return its stdout."""
    result = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                            text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    return result.stdout


def core_files():
    """Every source file of the core: the four packages and the config modules."""
    files = [PACKAGE / f'{name}.py' for name in CORE_MODULES]
    for name in CORE_PACKAGES:
        files.extend(sorted((PACKAGE / name).glob('*.py')))
    return files


def module_name(path):
    """Return the dotted module name of a source file of the package."""
    parts = path.relative_to(ROOT).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def imported_modules(path):
    """Every module a file imports, at any level (function-level imports included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f'{node.module}.{alias.name}' for alias in node.names)
    return names


def test_reading_a_run_config_imports_neither_torch_nor_pymunk():
    out = fresh(
        'import sys\n'
        'from raed_ros import run_config\n'
        "config = run_config.load('config/default.yaml', {'aurora.iterations': 3})\n"
        'from raed_ros.aurora import AuroraConfig\n'
        'from raed_ros.cell import CellConfig, draw_distraction\n'
        'from raed_ros.models import TrainingConfig\n'
        "draw_distraction('air_hockey', 1.0, 0, 0)\n"
        'assert isinstance(config.aurora, AuroraConfig), config.aurora\n'
        'assert isinstance(config.cell, CellConfig) and isinstance(config.training, '
        'TrainingConfig)\n'
        "print(sorted(m for m in ('torch', 'pymunk', 'rclpy') if m in sys.modules))\n")
    assert out.strip() == '[]', out


def test_no_core_module_imports_rclpy():
    modules = [module_name(path) for path in core_files()]
    # Statically, at any level of a file ...
    for path in core_files():
        ros = sorted(name for name in imported_modules(path)
                     if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'rclpy_message'))
        assert not ros, f'{path.relative_to(ROOT)} imports {ros}'
    # ... and at run time, every core module imported in a fresh interpreter.
    out = fresh('import importlib, sys\n'
                f'for name in {modules!r}:\n'
                '    importlib.import_module(name)\n'
                "print('rclpy' in sys.modules, len(sys.modules) > 100)\n")
    assert out.split() == ['False', 'True'], out


def test_run_config_and_the_aurora_package_do_not_import_each_other():
    # raed run (raed_ros.aurora.run) reads run configs, so run_config and the
    # section modules it reads must not import anything of the aurora package.
    for name in ('run_config', 'search_config', 'config'):
        aurora = sorted(module for module in imported_modules(PACKAGE / f'{name}.py')
                        if module.startswith('raed_ros.aurora'))
        assert not aurora, f'raed_ros/{name}.py imports {aurora}'
    # The lower layers never import the configuration of a whole run.
    for package in ('cell', 'models'):
        for path in sorted((PACKAGE / package).glob('*.py')):
            upward = sorted(module for module in imported_modules(path)
                            if module.startswith(('raed_ros.run_config', 'raed_ros.aurora',
                                                  'raed_ros.nodes', 'raed_ros.experiment')))
            assert not upward, f'{path.relative_to(ROOT)} imports {upward}'


def test_lazy_package_names_resolve_and_unknown_names_fail():
    import raed_ros.aurora as aurora
    import raed_ros.cell as cell
    import raed_ros.models as models
    for package in (aurora, cell, models):
        for name in package.__all__:
            assert getattr(package, name) is not None
            assert name in dir(package)
    try:
        cell.NoSuchThing
    except AttributeError as error:
        assert 'NoSuchThing' in str(error)
    else:
        raise AssertionError('an unknown name must raise AttributeError')
