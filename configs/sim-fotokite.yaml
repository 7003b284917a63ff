version: 1
provenance:
  what: simulated Fotokite Pro fitted to the lab's flights by missiond calibrate
  logs:
  - tests/data/fotokite-iros2018/logs/20180208183103.txt
  - tests/data/fotokite-iros2018/logs/20180208184356.txt
  - tests/data/fotokite-iros2018/logs/20180208185804.txt
  - tests/data/fotokite-iros2018/logs/20180208190140.txt
  - tests/data/fotokite-iros2018/logs/20180208190525.txt
  - tests/data/fotokite-iros2018/logs/20180208191030.txt
  - tests/data/fotokite-iros2018/logs/20180208191449.txt
  - tests/data/fotokite-iros2018/logs/20180208192547.txt
  - tests/data/fotokite-iros2018/logs/20180208193007.txt
  - tests/data/fotokite-iros2018/logs/20180208193507.txt
  - tests/data/fotokite-iros2018/logs/20180208200116.txt
  executor: the lab's (oredions/Fotokite at 0256bf67, Fotokite.cpp goToWaypoint), missiond.executor.lab_executor_config
  distance: sum over logs of the squared relative errors of duration and estimate path length, plus 0.25
    x that of the p95 time per waypoint
  units: the logs' (0.00406 m per encoder count, the 2018 build's scale)
  fitted: '2026-12-17'
  evaluations: 40
  objective: 4.07943
vehicle:
  reel_speed_max_m_s: 0.1345
  response_time_s: 1.06274
  wobble_std_m: 0.03963
  wobble_time_s: 1.73164
  sensor_delay_s: 0.54445
  angle_noise_rad: 0.01571
sensing:
  sensor_rate_hz: 1.0
  angle_quantum_rad: 0.01
  encoder_tick_m: 0.00406
fit:
  '20180208183103':
    logged:
      duration_s: 83.9286
      estimate_path_m: 15.1869
      waypoint_time_mean_s: 0.1849
      waypoint_time_p95_s: 0.5594
      mean_distance_to_target_m: 0.3776
      waypoints: 454
      completed: true
    simulated:
      duration_s: 79.0
      estimate_path_m: 12.7835
      waypoint_time_mean_s: 0.1761
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4884
      waypoints: 454
      completed: true
    duration_error: -0.0587
    path_error: -0.1583
  '20180208184356':
    logged:
      duration_s: 77.9333
      estimate_path_m: 16.1973
      waypoint_time_mean_s: 0.1717
      waypoint_time_p95_s: 0.6783
      mean_distance_to_target_m: 0.3708
      waypoints: 454
      completed: true
    simulated:
      duration_s: 70.0
      estimate_path_m: 11.5083
      waypoint_time_mean_s: 0.1563
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4789
      waypoints: 454
      completed: true
    duration_error: -0.1018
    path_error: -0.2895
  '20180208185804':
    logged:
      duration_s: 74.9231
      estimate_path_m: 13.245
      waypoint_time_mean_s: 0.165
      waypoint_time_p95_s: 0.5482
      mean_distance_to_target_m: 0.3671
      waypoints: 454
      completed: true
    simulated:
      duration_s: 85.0
      estimate_path_m: 12.7899
      waypoint_time_mean_s: 0.1893
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4712
      waypoints: 454
      completed: true
    duration_error: 0.1345
    path_error: -0.0344
  '20180208190140':
    logged:
      duration_s: 82.0
      estimate_path_m: 19.0559
      waypoint_time_mean_s: 0.385
      waypoint_time_p95_s: 0.7221
      mean_distance_to_target_m: 0.2323
      waypoints: 213
      completed: false
    simulated:
      duration_s: 81.0
      estimate_path_m: 11.1203
      waypoint_time_mean_s: 0.3847
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.2778
      waypoints: 213
      completed: true
    duration_error: -0.0122
    path_error: -0.4164
  '20180208190525':
    logged:
      duration_s: 70.9375
      estimate_path_m: 12.9987
      waypoint_time_mean_s: 0.1562
      waypoint_time_p95_s: 0.5
      mean_distance_to_target_m: 0.3688
      waypoints: 454
      completed: true
    simulated:
      duration_s: 68.0
      estimate_path_m: 10.9726
      waypoint_time_mean_s: 0.1519
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.467
      waypoints: 454
      completed: true
    duration_error: -0.0414
    path_error: -0.1559
  '20180208191030':
    logged:
      duration_s: 71.8571
      estimate_path_m: 13.3362
      waypoint_time_mean_s: 0.1583
      waypoint_time_p95_s: 0.4038
      mean_distance_to_target_m: 0.3791
      waypoints: 454
      completed: true
    simulated:
      duration_s: 83.0
      estimate_path_m: 12.8912
      waypoint_time_mean_s: 0.1849
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4823
      waypoints: 454
      completed: true
    duration_error: 0.1551
    path_error: -0.0334
  '20180208191449':
    logged:
      duration_s: 76.9444
      estimate_path_m: 13.9291
      waypoint_time_mean_s: 0.1695
      waypoint_time_p95_s: 0.5
      mean_distance_to_target_m: 0.3664
      waypoints: 454
      completed: true
    simulated:
      duration_s: 63.0
      estimate_path_m: 10.0367
      waypoint_time_mean_s: 0.1409
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4459
      waypoints: 454
      completed: true
    duration_error: -0.1812
    path_error: -0.2794
  '20180208192547':
    logged:
      duration_s: 29.0
      estimate_path_m: 8.0133
      waypoint_time_mean_s: 0.1429
      waypoint_time_p95_s: 0.2085
      mean_distance_to_target_m: 0.3587
      waypoints: 203
      completed: false
    simulated:
      duration_s: 28.0
      estimate_path_m: 4.4321
      waypoint_time_mean_s: 0.1462
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4563
      waypoints: 198
      completed: false
    duration_error: -0.0345
    path_error: -0.4469
  '20180208193007':
    logged:
      duration_s: 77.9524
      estimate_path_m: 20.4294
      waypoint_time_mean_s: 0.1581
      waypoint_time_p95_s: 0.2886
      mean_distance_to_target_m: 0.3774
      waypoints: 493
      completed: true
    simulated:
      duration_s: 83.0
      estimate_path_m: 14.8672
      waypoint_time_mean_s: 0.1703
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.5456
      waypoints: 493
      completed: true
    duration_error: 0.0648
    path_error: -0.2723
  '20180208193507':
    logged:
      duration_s: 59.0
      estimate_path_m: 13.3067
      waypoint_time_mean_s: 0.25
      waypoint_time_p95_s: 0.3646
      mean_distance_to_target_m: 0.4177
      waypoints: 236
      completed: false
    simulated:
      duration_s: 58.0
      estimate_path_m: 5.5231
      waypoint_time_mean_s: 0.2498
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4521
      waypoints: 236
      completed: true
    duration_error: -0.0169
    path_error: -0.5849
  '20180208200116':
    logged:
      duration_s: 48.0
      estimate_path_m: 13.7703
      waypoint_time_mean_s: 0.8571
      waypoint_time_p95_s: 3.6083
      mean_distance_to_target_m: 0.7176
      waypoints: 56
      completed: false
    simulated:
      duration_s: 47.0
      estimate_path_m: 8.3488
      waypoint_time_mean_s: 0.8562
      waypoint_time_p95_s: 2.25
      mean_distance_to_target_m: 0.9274
      waypoints: 56
      completed: true
    duration_error: -0.0208
    path_error: -0.3937
held_out:
  '20180208183103':
    logged:
      duration_s: 83.9286
      estimate_path_m: 15.1869
      waypoint_time_mean_s: 0.1849
      waypoint_time_p95_s: 0.5594
      mean_distance_to_target_m: 0.3776
      waypoints: 454
      completed: true
    simulated:
      duration_s: 99.0
      estimate_path_m: 25.7885
      waypoint_time_mean_s: 0.2202
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.5238
      waypoints: 454
      completed: true
    duration_error: 0.1796
    path_error: 0.6981
    fitted_on:
    - '20180208184356'
    - '20180208190140'
    - '20180208191030'
    - '20180208192547'
    - '20180208193507'
    params: &id001
      reel_speed_max_m_s: 0.15
      response_time_s: 0.8
      wobble_std_m: 0.12
      wobble_time_s: 1.5
      sensor_delay_s: 0.4
      angle_noise_rad: 0.01
  '20180208185804':
    logged:
      duration_s: 74.9231
      estimate_path_m: 13.245
      waypoint_time_mean_s: 0.165
      waypoint_time_p95_s: 0.5482
      mean_distance_to_target_m: 0.3671
      waypoints: 454
      completed: true
    simulated:
      duration_s: 61.0
      estimate_path_m: 16.3199
      waypoint_time_mean_s: 0.1365
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.5174
      waypoints: 454
      completed: true
    duration_error: -0.1858
    path_error: 0.2322
    fitted_on:
    - '20180208184356'
    - '20180208190140'
    - '20180208191030'
    - '20180208192547'
    - '20180208193507'
    params: *id001
  '20180208190525':
    logged:
      duration_s: 70.9375
      estimate_path_m: 12.9987
      waypoint_time_mean_s: 0.1562
      waypoint_time_p95_s: 0.5
      mean_distance_to_target_m: 0.3688
      waypoints: 454
      completed: true
    simulated:
      duration_s: 52.0
      estimate_path_m: 14.8529
      waypoint_time_mean_s: 0.1166
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.5047
      waypoints: 454
      completed: true
    duration_error: -0.267
    path_error: 0.1426
    fitted_on:
    - '20180208184356'
    - '20180208190140'
    - '20180208191030'
    - '20180208192547'
    - '20180208193507'
    params: *id001
  '20180208191449':
    logged:
      duration_s: 76.9444
      estimate_path_m: 13.9291
      waypoint_time_mean_s: 0.1695
      waypoint_time_p95_s: 0.5
      mean_distance_to_target_m: 0.3664
      waypoints: 454
      completed: true
    simulated:
      duration_s: 60.0
      estimate_path_m: 16.8873
      waypoint_time_mean_s: 0.1343
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4886
      waypoints: 454
      completed: true
    duration_error: -0.2202
    path_error: 0.2124
    fitted_on:
    - '20180208184356'
    - '20180208190140'
    - '20180208191030'
    - '20180208192547'
    - '20180208193507'
    params: *id001
  '20180208193007':
    logged:
      duration_s: 77.9524
      estimate_path_m: 20.4294
      waypoint_time_mean_s: 0.1581
      waypoint_time_p95_s: 0.2886
      mean_distance_to_target_m: 0.3774
      waypoints: 493
      completed: true
    simulated:
      duration_s: 26.0
      estimate_path_m: 7.2531
      waypoint_time_mean_s: 0.1242
      waypoint_time_p95_s: 0.0
      mean_distance_to_target_m: 0.6649
      waypoints: 217
      completed: false
    duration_error: -0.6665
    path_error: -0.645
    fitted_on:
    - '20180208184356'
    - '20180208190140'
    - '20180208191030'
    - '20180208192547'
    - '20180208193507'
    params: *id001
  '20180208200116':
    logged:
      duration_s: 48.0
      estimate_path_m: 13.7703
      waypoint_time_mean_s: 0.8571
      waypoint_time_p95_s: 3.6083
      mean_distance_to_target_m: 0.7176
      waypoints: 56
      completed: false
    simulated:
      duration_s: 47.0
      estimate_path_m: 12.2563
      waypoint_time_mean_s: 0.8562
      waypoint_time_p95_s: 4.0
      mean_distance_to_target_m: 0.9485
      waypoints: 56
      completed: true
    duration_error: -0.0208
    path_error: -0.1099
    fitted_on:
    - '20180208184356'
    - '20180208190140'
    - '20180208191030'
    - '20180208192547'
    - '20180208193507'
    params: *id001
  '20180208184356':
    logged:
      duration_s: 77.9333
      estimate_path_m: 16.1973
      waypoint_time_mean_s: 0.1717
      waypoint_time_p95_s: 0.6783
      mean_distance_to_target_m: 0.3708
      waypoints: 454
      completed: true
    simulated:
      duration_s: 69.0
      estimate_path_m: 13.7822
      waypoint_time_mean_s: 0.1541
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4692
      waypoints: 454
      completed: true
    duration_error: -0.1146
    path_error: -0.1491
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190525'
    - '20180208191449'
    - '20180208193007'
    - '20180208200116'
    params: &id002
      reel_speed_max_m_s: 0.20412
      response_time_s: 1.08863
      wobble_std_m: 0.04762
      wobble_time_s: 0.81004
      sensor_delay_s: 0.56236
      angle_noise_rad: 0.01361
  '20180208190140':
    logged:
      duration_s: 82.0
      estimate_path_m: 19.0559
      waypoint_time_mean_s: 0.385
      waypoint_time_p95_s: 0.7221
      mean_distance_to_target_m: 0.2323
      waypoints: 213
      completed: false
    simulated:
      duration_s: 81.0
      estimate_path_m: 14.4261
      waypoint_time_mean_s: 0.5613
      waypoint_time_p95_s: 4.75
      mean_distance_to_target_m: 0.3133
      waypoints: 146
      completed: false
    duration_error: -0.0122
    path_error: -0.243
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190525'
    - '20180208191449'
    - '20180208193007'
    - '20180208200116'
    params: *id002
  '20180208191030':
    logged:
      duration_s: 71.8571
      estimate_path_m: 13.3362
      waypoint_time_mean_s: 0.1583
      waypoint_time_p95_s: 0.4038
      mean_distance_to_target_m: 0.3791
      waypoints: 454
      completed: true
    simulated:
      duration_s: 77.0
      estimate_path_m: 15.2513
      waypoint_time_mean_s: 0.1717
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4946
      waypoints: 454
      completed: true
    duration_error: 0.0716
    path_error: 0.1436
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190525'
    - '20180208191449'
    - '20180208193007'
    - '20180208200116'
    params: *id002
  '20180208192547':
    logged:
      duration_s: 29.0
      estimate_path_m: 8.0133
      waypoint_time_mean_s: 0.1429
      waypoint_time_p95_s: 0.2085
      mean_distance_to_target_m: 0.3587
      waypoints: 203
      completed: false
    simulated:
      duration_s: 27.0
      estimate_path_m: 5.1839
      waypoint_time_mean_s: 0.1527
      waypoint_time_p95_s: 1.0
      mean_distance_to_target_m: 0.4612
      waypoints: 183
      completed: false
    duration_error: -0.069
    path_error: -0.3531
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190525'
    - '20180208191449'
    - '20180208193007'
    - '20180208200116'
    params: *id002
  '20180208193507':
    logged:
      duration_s: 59.0
      estimate_path_m: 13.3067
      waypoint_time_mean_s: 0.25
      waypoint_time_p95_s: 0.3646
      mean_distance_to_target_m: 0.4177
      waypoints: 236
      completed: false
    simulated:
      duration_s: 25.0
      estimate_path_m: 5.0942
      waypoint_time_mean_s: 0.1224
      waypoint_time_p95_s: 0.0
      mean_distance_to_target_m: 0.5997
      waypoints: 212
      completed: false
    duration_error: -0.5763
    path_error: -0.6172
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190525'
    - '20180208191449'
    - '20180208193007'
    - '20180208200116'
    params: *id002
