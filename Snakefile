# XD-MAP: LiDAR pseudo labels from camera instance masks through a semantic parametric map.
# No logic here: configuration, report, one include per stage, and the final targets.
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/poses.smk"
include: "workflow/rules/mapping.smk"
include: "workflow/rules/labels.smk"


rule all:
    default_target: True
    input:
        final_targets(),
