# Validation of the config, wildcard constraints and input functions; no rules.
from xdmap.config import validate_config
from xdmap.workflow import final_targets_for

validate_config(config, source="config")


wildcard_constraints:
    seq="|".join(config["sequences"]),
    city="|".join(config["cities"]),
    variant="|".join(config["labels"]["variants"]),
    mc="mc|nomc",


# the label figures: the first sequence, XD-MAP first, then the baselines that are rendered
FIGURE_SEQUENCE = list(config["sequences"])[0]
FIGURE_VARIANTS = [
    v
    for v in ("xdmap_r50_f10_mc", "b1_r50_f10_mc", "b2_r50_f10_mc")
    if v in config["labels"]["variants"]
]


def final_targets():
    return final_targets_for(config)


def city_of(wildcards):
    return f"results/cities/{config['sequences'][wildcards.seq]['city']}"


def drives_in_city(wildcards):
    return [
        f"results/drives/{s}"
        for s, spec in config["sequences"].items()
        if spec["city"] == wildcards.city
    ]


# Rules get only the config sections they read, so that a change elsewhere (a detector
# threshold, say) does not rerun the simulation through Snakemake's params trigger.
def city_spec(wildcards):
    return config["cities"][wildcards.city]


def sequence_spec(wildcards):
    return config["sequences"][wildcards.seq]


def city_spec_of_sequence(wildcards):
    return config["cities"][config["sequences"][wildcards.seq]["city"]]
