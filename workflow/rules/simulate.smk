# Stage 1: the synthetic city and raw drives (architecture section 4), simulated or imported, checked
# against the contract.


rule effective_config:
    output:
        "results/config.yaml",
    log:
        "results/logs/effective_config.log",
    benchmark:
        "results/benchmarks/effective_config.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("effective_config"),
        runtime=runtime_of("effective_config"),
    params:
        config=config,
    script:
        "../scripts/effective_config.py"


rule build_city:
    output:
        directory("results/cities/{city}"),
    log:
        "results/logs/build_city/{city}.log",
    benchmark:
        "results/benchmarks/build_city/{city}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("build_city"),
        runtime=runtime_of("build_city"),
    params:
        city=city_spec,
        seed=config["seed"],
    script:
        "../scripts/build_city.py"


# A sequence is simulated in simulation.chunks parts (scatter), each frame from its own random
# stream, and assembled into the drive (gather): the same bytes for any number of parts.
scattergather:
    simulate=config["simulation"]["chunks"],


rule simulate_frames:
    input:
        city=city_of,
    output:
        temp(directory("results/simulation/{seq}/{scatteritem}")),
    log:
        "results/logs/simulate_frames/{seq}/{scatteritem}.log",
    benchmark:
        "results/benchmarks/simulate_frames/{seq}/{scatteritem}.tsv"
    wildcard_constraints:
        seq=SIMULATED,
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("simulate_frames"),
        runtime=runtime_of("simulate_frames"),
    params:
        sequence=sequence_spec,
        sensors=config["sensors"],
        seed=config["seed"],
    script:
        "../scripts/simulate_frames.py"


rule simulate_drive:
    input:
        city=city_of,
        parts=gather.simulate("results/simulation/{{seq}}/{scatteritem}"),
    output:
        directory("results/drives/{seq}"),
    log:
        "results/logs/simulate_drive/{seq}.log",
    benchmark:
        "results/benchmarks/simulate_drive/{seq}.tsv"
    wildcard_constraints:
        seq=SIMULATED,
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("simulate_drive"),
        runtime=runtime_of("simulate_drive"),
    params:
        sequence=sequence_spec,
        sensors=config["sensors"],
        seed=config["seed"],
    script:
        "../scripts/simulate_drive.py"


rule check_drive:
    input:
        drive="results/drives/{seq}",
    output:
        "results/{seq}/drive_summary.json",
    log:
        "results/logs/check_drive/{seq}.log",
    benchmark:
        "results/benchmarks/check_drive/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("check_drive"),
        runtime=runtime_of("check_drive"),
    script:
        "../scripts/check_drive.py"


rule plot_city:
    input:
        city="results/cities/{city}",
        drives=drives_in_city,
        checked=checked_drives_in_city,
    output:
        report(
            "results/figures/city_{city}.png",
            caption="../report/city_map.rst",
            category="Synthetic city",
        ),
    log:
        "results/logs/plot_city/{city}.log",
    benchmark:
        "results/benchmarks/plot_city/{city}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("plot_city"),
        runtime=runtime_of("plot_city"),
    params:
        test_areas=test_areas_of_city,
    script:
        "../scripts/plot_city.py"


# Real drives: a KITTI-360 drive of the download the config names (sequences.<id>.kitti360)
# written as the sequence's raw drive, in place of a simulated one (README: Real drives).
rule import_kitti360:
    input:
        unpack(kitti360_sources),
    output:
        drive=directory("results/drives/{seq}"),
        report="results/{seq}/import.json",
    log:
        "results/logs/import_kitti360/{seq}.log",
    benchmark:
        "results/benchmarks/import_kitti360/{seq}.tsv"
    wildcard_constraints:
        seq=IMPORTED,
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("import_kitti360"),
        runtime=runtime_of("import_kitti360"),
    params:
        kitti360=lambda wildcards: config["sequences"][wildcards.seq]["kitti360"],
    script:
        "../scripts/import_kitti360.py"
