"""Training precision in a run's summary: CPU model and bfloat16 support, device, dtype."""

from raed_ros.aurora import recorder
from raed_ros.models import make_representation, TrainingConfig
import torch

CPUINFO = """processor\t: 0
model name\t: Intel(R) Xeon(R) Platinum 8480C
flags\t\t: fpu sse2 avx2 avx512f avx512_bf16 amx_bf16 amx_tile
processor\t: 1
model name\t: Intel(R) Xeon(R) Platinum 8480C
flags\t\t: fpu sse2 avx2 avx512f avx512_bf16 amx_bf16 amx_tile
"""


def test_cpu_description_names_the_bfloat16_support():
    assert recorder.cpu_description(CPUINFO) == ('Intel(R) Xeon(R) Platinum 8480C', 'amx')
    assert recorder.cpu_description(CPUINFO.replace(' amx_bf16', ''))[1] == 'avx512_bf16'
    avx2 = CPUINFO.replace(' avx512_bf16', '').replace(' amx_bf16', '')
    assert recorder.cpu_description(avx2)[1] == 'avx2'
    assert recorder.cpu_description('model name : x\nflags : fpu sse2\n') == ('x', 'baseline')
    assert recorder.cpu_description('') == (None, 'baseline')


def test_training_precision_reports_the_fast_paths_dtype(tmp_path):
    cpuinfo = tmp_path / 'cpuinfo'
    cpuinfo.write_text(CPUINFO)
    forced = make_representation('raed', 'air_hockey', TrainingConfig(
        device='cpu', fast_dtype='float32', threads=1), seed=0)
    precision = recorder.training_precision(forced, cpuinfo_path=cpuinfo)
    assert precision == {'device': 'cpu', 'dtype': 'float32', 'threads': 1, 'micro_batch': 32,
                         'cpu_model': 'Intel(R) Xeon(R) Platinum 8480C', 'cpu_bf16': 'amx',
                         'torch': torch.__version__}
    chosen = make_representation('ae', 'air_hockey', TrainingConfig(
        device='cpu', fast_dtype='bfloat16'), seed=0)
    precision = recorder.training_precision(chosen, cpuinfo_path=tmp_path / 'missing')
    assert precision['dtype'] == 'bfloat16' and precision['cpu_model'] is None
    assert precision['threads'] == torch.get_num_threads()

    class Report:
        dtype = 'float32'
    # What the last training reported wins over what the config would pick.
    assert recorder.training_precision(chosen, Report())['dtype'] == 'float32'
