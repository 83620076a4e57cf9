# XD-MAP: LiDAR pseudo labels from camera instance masks through a semantic parametric map.
# No logic here: configuration, report, one include per stage, and the final targets.
from snakemake.utils import min_version

min_version("9.0")


# The default config runs unless the command line names its own: `--configfile X` runs X
# alone (Snakemake would deep-merge it onto the default), while `--config key=value` still
# edits the default. Not `replace-workflow-config` in a profile: with it, Snakemake drops
# the workflow's config for any command-line config, a bare `--config key=value` included.
if not workflow.overwrite_configfiles:

    configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/poses.smk"
include: "workflow/rules/mapping.smk"
include: "workflow/rules/labels.smk"
include: "workflow/rules/models.smk"
include: "workflow/rules/browser.smk"


# the studies simulate a sequence anew: a config of imported drives alone has none to offer
if targets.simulated_sequences(config):

    include: "workflow/rules/studies.smk"


rule all:
    default_target: True
    input:
        final_targets(),
