# Studies that users run on purpose, each its own target (none is part of `all`). The LiDAR
# resolution study (`snakemake --cores 2 resolution_study`; xdmap.studies.resolution): the
# sequence studies.resolution.sequence driven, mapped, labelled, scored and trained at every
# resolution of studies.resolution.lidars, with the main run's detections, poses and split.
from xdmap.studies import resolution

STUDY = resolution.ResolutionStudy.from_config(config)
# resources: the jobs that work on the study's drives keep the envelope measured here on the
# default seq1 up to 128x1812 (results/benchmarks/resolution_*: 0.25-0.8 GB and 0.5-4 min; the
# training cost twice the 2.5 GB peak measured at 128x1812), since resources.csv holds no study
# job yet to fit their lines; the summaries and the table take model_tables' (small tables)


wildcard_constraints:
    lidar="|".join(STUDY.names),


rule resolution_drive:
    input:
        city=city_of,
    output:
        drive=directory("results/studies/resolution/{lidar}/drives/{seq}"),
        simulation="results/studies/resolution/{lidar}/timing/{seq}/simulation.json",
        scan="results/studies/resolution/{lidar}/timing/{seq}/lidar_scan.json",
    log:
        "results/logs/resolution_drive/{lidar}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_drive/{lidar}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=240,
    params:
        sequence=sequence_spec,
        sensors=config["sensors"],
        seed=config["seed"],
        scan_timing_every=STUDY.scan_timing_every,
    script:
        "../scripts/resolution_drive.py"


rule resolution_map:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        rejected="results/studies/resolution/{lidar}/{seq}/map_rejected.parquet",
        timing="results/studies/resolution/{lidar}/timing/{seq}/map_fit.json",
    log:
        "results/logs/resolution_map/{lidar}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_map/{lidar}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        mapping=targets.mapping_params(config),
    script:
        "../scripts/resolution_map.py"


rule resolution_map_quality:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        counts="results/studies/resolution/{lidar}/{seq}/map_quality_counts.parquet",
        errors="results/studies/resolution/{lidar}/{seq}/map_quality_errors.parquet",
    log:
        "results/logs/resolution_map_quality/{lidar}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_map_quality/{lidar}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        evaluation=config["evaluation"],
    script:
        "../scripts/map_quality.py"


rule resolution_labels:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
        split="results/{seq}/split.parquet",
    output:
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        timing="results/studies/resolution/{lidar}/timing/{seq}/rendering_{variant}.json",
    log:
        "results/logs/resolution_labels/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_labels/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        labels=targets.label_params(config),
    script:
        "../scripts/resolution_labels.py"


rule resolution_label_quality:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        poses="results/{seq}/poses.parquet",
    output:
        "results/studies/resolution/{lidar}/labels/{variant}/{seq}/quality.json",
    log:
        "results/logs/resolution_label_quality/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_label_quality/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        panoptic_min_points=config["labels"]["panoptic_min_points"],
    script:
        "../scripts/label_quality.py"


rule resolution_label_breakdown:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        errors="results/studies/resolution/{lidar}/{seq}/map_quality_errors.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        distance="results/studies/resolution/{lidar}/labels/{variant}/{seq}/breakdown_distance.parquet",
        losses="results/studies/resolution/{lidar}/labels/{variant}/{seq}/breakdown_losses.parquet",
    log:
        "results/logs/resolution_label_breakdown/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_label_breakdown/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        labels=targets.label_params(config),
        bin_m=config["evaluation"]["breakdown_bin_m"],
        bins=config["evaluation"]["breakdown_bins"],
    script:
        "../scripts/label_breakdown.py"


rule resolution_training_cost:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        split="results/{seq}/split.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        "results/studies/resolution/{lidar}/training/{task}/{variant}/{seq}.json",
    log:
        "results/logs/resolution_training_cost/{lidar}/{task}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_training_cost/{lidar}/{task}/{variant}/{seq}.tsv"
    conda:
        ENV
    threads: config["training"]["threads"]
    resources:
        mem_mb=5000,
        runtime=60,
    params:
        training=config["training"],
        steps=STUDY.train_steps,
        seed=config["seed"],
    script:
        "../scripts/resolution_training_cost.py"


rule resolution_summary:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        quality="results/studies/resolution/{lidar}/labels/{variant}/{seq}/quality.json",
        counts="results/studies/resolution/{lidar}/{seq}/map_quality_counts.parquet",
        errors="results/studies/resolution/{lidar}/{seq}/map_quality_errors.parquet",
        distance="results/studies/resolution/{lidar}/labels/{variant}/{seq}/breakdown_distance.parquet",
        timings=[
            "results/studies/resolution/{lidar}/timing/{seq}/simulation.json",
            "results/studies/resolution/{lidar}/timing/{seq}/lidar_scan.json",
            "results/studies/resolution/{lidar}/timing/{seq}/map_fit.json",
            "results/studies/resolution/{lidar}/timing/{seq}/rendering_{variant}.json",
        ],
        costs=expand(
            "results/studies/resolution/{{lidar}}/training/{task}/{{variant}}/{{seq}}.json",
            task=targets.TASKS,
        ),
    output:
        "results/studies/resolution/{lidar}/summary/{variant}/{seq}.json",
    log:
        "results/logs/resolution_summary/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_summary/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("model_tables"),
        runtime=runtime_of("model_tables"),
    script:
        "../scripts/resolution_summary.py"


rule resolution_table:
    input:
        summaries=expand(
            "results/studies/resolution/{lidar}/summary/{variant}/{seq}.json",
            lidar=STUDY.names,
            variant=STUDY.variant,
            seq=STUDY.sequence,
        ),
        splits=resolution.split_inputs(config),
    output:
        csv=report(
            "results/tables/resolution_study.csv",
            caption="../report/resolution_study.rst",
            category="Studies",
        ),
        md="results/tables/resolution_study.md",
        distance_csv=report(
            "results/tables/resolution_by_distance.csv",
            caption="../report/resolution_study.rst",
            category="Studies",
        ),
        distance_md="results/tables/resolution_by_distance.md",
        figure=report(
            "results/figures/resolution_study.png",
            caption="../report/resolution_study.rst",
            category="Studies",
        ),
    log:
        "results/logs/resolution_table.log",
    benchmark:
        "results/benchmarks/resolution_table.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("model_tables"),
        runtime=runtime_of("model_tables"),
    params:
        order=STUDY.names,
        baseline=STUDY.baseline.name,
        variant=STUDY.variant,
        sequence=STUDY.sequence,
        training=config["training"],
    script:
        "../scripts/resolution_table.py"


rule resolution_study:
    input:
        STUDY.outputs(),


# The learning-curve study (`snakemake --cores 2 learning_curves`; xdmap.studies.learning_curves):
# the headline variants of each task trained at several budgets (factors on the steps), seed 0,
# scored against the truth; budget x1 is the main run's seed-0 model.
from xdmap.studies import learning_curves

CURVES = learning_curves.LearningCurves.from_config(config)


wildcard_constraints:
    budget="x[0-9]+(p[0-9]+)?",


rule learning_curve_train:
    input:
        unpack(training_inputs),
        split_check="results/split_check.json",
    output:
        model="results/studies/learning_curves/models/{task}/{variant}/{budget}/model.pt",
        normalisation="results/studies/learning_curves/models/{task}/{variant}/{budget}/normalisation.yaml",
        config="results/studies/learning_curves/models/{task}/{variant}/{budget}/train_config.yaml",
        curve_csv="results/studies/learning_curves/models/{task}/{variant}/{budget}/loss.csv",
        curve_png="results/studies/learning_curves/models/{task}/{variant}/{budget}/loss.png",
    log:
        "results/logs/learning_curve_train/{task}/{variant}/{budget}.log",
    benchmark:
        "results/benchmarks/learning_curve_train/{task}/{variant}/{budget}.tsv"
    conda:
        ENV
    threads: config["training"]["threads"]
    resources:
        mem_mb=mem_mb_of("train"),
        runtime=lambda w: int(
            training_runtime(w) * learning_curves.budget_factor(w.budget)
        )
        + 1,
        gpu=training_gpus,
    params:
        training=training_params,
        seed=config["seed"],
    script:
        "../scripts/learning_curve_train.py"


rule learning_curve_evaluate:
    input:
        unpack(lambda w: CURVES.evaluation_inputs(config, w.task, w.variant, w.budget)),
        split_check="results/split_check.json",
    output:
        metrics="results/studies/learning_curves/metrics/{task}/{variant}/{budget}.json",
        predictions=temp(
            directory(
                "results/studies/learning_curves/predictions/{task}/{variant}/{budget}"
            )
        ),
    log:
        "results/logs/learning_curve_evaluate/{task}/{variant}/{budget}.log",
    benchmark:
        "results/benchmarks/learning_curve_evaluate/{task}/{variant}/{budget}.tsv"
    conda:
        ENV
    threads: config["training"]["threads"]
    resources:
        mem_mb=mem_mb_of("evaluate"),
        runtime=runtime_of("evaluate"),
        gpu=training_gpus,
    params:
        training=targets.evaluation_params(config),
        panoptic_min_points=config["labels"]["panoptic_min_points"],
    script:
        "../scripts/learning_curve_evaluate.py"


rule learning_curves:
    input:
        metrics=CURVES.metrics(),
        configs=CURVES.train_configs(),
    output:
        table_csv=report(
            "results/tables/learning_curves.csv",
            caption="../report/learning_curves.rst",
            category="Studies",
        ),
        table_md="results/tables/learning_curves.md",
        ordering_csv="results/tables/learning_curves_ordering.csv",
        ordering_md="results/tables/learning_curves_ordering.md",
        figure=report(
            "results/figures/learning_curves.png",
            caption="../report/learning_curves.rst",
            category="Studies",
        ),
    log:
        "results/logs/learning_curves.log",
    benchmark:
        "results/benchmarks/learning_curves.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("model_tables"),
        runtime=runtime_of("model_tables"),
    params:
        order=list(CURVES.variants),
    script:
        "../scripts/learning_curves.py"
