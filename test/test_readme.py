"""README.md's figures come from commands, and each is pinned here within 5 %.

Every table of figures in the README sits between two markers naming the command that
prints it::

    <!-- figures: campaign -->
    | ... the table as the command printed it ... |
    <!-- end figures -->

The test runs the command again and compares the README's table cell by cell: text cells
(names, 'inf', '-') equal, numbers within 5 % (a figure printed as 0 stands for anything
below 5e-3 in size). The benchmark table is not pinned (machine-dependent timings; it says
so and where it comes from).
"""
from __future__ import annotations

import subprocess
import sys

import pytest

from auv_dive_campaign import report as campaign_report
from auv_dive_campaign import storage
from figures import README, REPO, mismatches, readme_blocks


def test_table_comparison_can_fail() -> None:
    readme = '| law | RMS |\n|---|---|\n| robust | 0.068 |\n| pid | inf |\n'
    assert mismatches(readme, readme) == []
    assert mismatches(readme, readme.replace('0.068', '0.0700')) == []       # within 5 %
    assert mismatches(readme, readme.replace('0.068', '0.0720')) != []       # 5.9 % off
    assert mismatches(readme, readme.replace('inf', '1.2')) != []
    assert mismatches(readme, readme.replace('pid', 'PID')) != []
    assert mismatches(readme, readme + '| paper | 1 |\n') != []
    pair = '| case | robust |\n|---|---|\n| paper | 0.0240 / 0.043 |\n'
    assert mismatches(pair, pair.replace('0.043', '0.044')) == []
    assert mismatches(pair, pair.replace('0.043', '0.046')) != []
    assert mismatches(pair, pair.replace('0.0240 / 0.043', 'diverged')) != []


def test_readme_starts_with_the_two_fresh_machine_commands() -> None:
    lines = README.read_text().splitlines()
    fence = lines.index('```bash')
    assert lines[fence + 1].startswith('make dive') and lines[fence + 2].startswith('make test')


@pytest.fixture(scope='module')
def campaign_table(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The example campaign's table, by the command the README names."""
    out = tmp_path_factory.mktemp('campaign') / 'example'
    res = subprocess.run([sys.executable, '-m', 'auv_dive_campaign.cli', 'run',
                          str(REPO / 'config' / 'campaign_example.yaml'), '--out', str(out),
                          '--workers', '2', '--no-progress', '--no-report'],
                         capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-2000:]
    rep = campaign_report.build_report(storage.read_results(out),
                                       storage.read_manifest(out).get('controllers'))
    return campaign_report.table_markdown(rep)


def test_readme_campaign_table_is_the_example_campaign(campaign_table: str) -> None:
    block = readme_blocks().get('campaign')
    assert block is not None, 'README has no <!-- figures: campaign --> block'
    problems = mismatches(block, campaign_table)
    assert not problems, '\n'.join(problems) + '\nproduced:\n' + campaign_table
