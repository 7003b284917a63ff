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
  telemetry: the world samples at sensing.sensor_rate_hz; the replay (missiond.calibration.LabLink) passes
    the length of one sample and the angles of the next, as the 2018 link sent them; hal.sim.world alone
    delivers both in every sample
  held_out_protocol: 2 folds, the logs dealt in turn plan by plan (missiond.calibration.deal_folds); each
    fold's logs replayed with the parameters fitted on the other folds; the vehicle below is fitted on
    all the logs
  replay: each simulated figure the mean of 3 seeds (0-2) of the simulated world
  command: missiond calibrate tests/data/fotokite-iros2018/logs/20180208183103.txt tests/data/fotokite-iros2018/logs/20180208184356.txt
    tests/data/fotokite-iros2018/logs/20180208185804.txt tests/data/fotokite-iros2018/logs/20180208190140.txt
    tests/data/fotokite-iros2018/logs/20180208190525.txt tests/data/fotokite-iros2018/logs/20180208191030.txt
    tests/data/fotokite-iros2018/logs/20180208191449.txt tests/data/fotokite-iros2018/logs/20180208192547.txt
    tests/data/fotokite-iros2018/logs/20180208193007.txt tests/data/fotokite-iros2018/logs/20180208193507.txt
    tests/data/fotokite-iros2018/logs/20180208200116.txt -o configs/sim-fotokite.yaml --folds 2 --max-evals
    40
  fitted: '2026-12-22'
  evaluations: 40
  objective: 0.9181
  errors_fit:
    '20180208183103': duration -7.1%, estimate path +0.3%
    '20180208184356': duration -8.3%, estimate path -9.9%
    '20180208185804': duration +1.3%, estimate path +7.3%
    '20180208190140': duration +17.8%, estimate path -2.2%
    '20180208190525': duration +3.3%, estimate path +8.2%
    '20180208191030': duration +11.4%, estimate path +14.1%
    '20180208191449': duration -2.2%, estimate path +5.8%
    '20180208192547': duration -11.7%, estimate path -12.2%
    '20180208193007': duration -4.0%, estimate path -22.0%
    '20180208193507': duration -15.8%, estimate path -19.6%
    '20180208200116': duration +13.3%, estimate path -12.2%
  errors_held_out:
    '20180208183103': duration -1.2%, estimate path +4.7%
    '20180208184356': duration -7.4%, estimate path -8.0%
    '20180208185804': duration +4.9%, estimate path +15.6%
    '20180208190140': duration +39.6%, estimate path +23.6%
    '20180208190525': duration +5.7%, estimate path +11.3%
    '20180208191030': duration +5.3%, estimate path +9.8%
    '20180208191449': duration -1.7%, estimate path +1.5%
    '20180208192547': duration -11.5%, estimate path -12.8%
    '20180208193007': duration +3.4%, estimate path -10.8%
    '20180208193507': duration -5.9%, estimate path -10.7%
    '20180208200116': duration +33.1%, estimate path +4.7%
vehicle:
  reel_speed_max_m_s: 0.09503
  response_time_s: 0.83641
  wobble_std_m: 0.05069
  wobble_time_s: 2.05639
  sensor_delay_s: 0.48734
  angle_noise_rad: 0.01545
sensing:
  sensor_rate_hz: 2.0
  angle_quantum_rad: 0.01
  encoder_tick_m: 0.00406
fit:
  '20180208183103':
    logged:
      duration_s: 83.9286
      estimate_path_m: 14.5004
      waypoint_time_mean_s: 0.1907
      waypoint_time_p95_s: 0.5675
      mean_distance_to_target_m: 0.3797
      waypoints: 440
      completed: true
    simulated:
      duration_s: 77.9355
      estimate_path_m: 14.55
      waypoint_time_mean_s: 0.1777
      waypoint_time_p95_s: 0.5201
      mean_distance_to_target_m: 0.3797
      waypoints: 439
      completed: true
    duration_error: -0.0714
    path_error: 0.0034
    logged_tail_s: 0.0
  '20180208184356':
    logged:
      duration_s: 76.9333
      estimate_path_m: 14.8836
      waypoint_time_mean_s: 0.1695
      waypoint_time_p95_s: 0.6558
      mean_distance_to_target_m: 0.3692
      waypoints: 454
      completed: true
    simulated:
      duration_s: 70.5818
      estimate_path_m: 13.4136
      waypoint_time_mean_s: 0.1555
      waypoint_time_p95_s: 0.4417
      mean_distance_to_target_m: 0.3757
      waypoints: 454
      completed: true
    duration_error: -0.0826
    path_error: -0.0988
    logged_tail_s: 0.0
  '20180208185804':
    logged:
      duration_s: 74.9231
      estimate_path_m: 13.1084
      waypoint_time_mean_s: 0.1966
      waypoint_time_p95_s: 0.5833
      mean_distance_to_target_m: 0.3813
      waypoints: 381
      completed: true
    simulated:
      duration_s: 75.881
      estimate_path_m: 14.0689
      waypoint_time_mean_s: 0.2001
      waypoint_time_p95_s: 0.6104
      mean_distance_to_target_m: 0.3838
      waypoints: 379
      completed: true
    duration_error: 0.0128
    path_error: 0.0733
    logged_tail_s: 0.0
  '20180208190140':
    logged:
      duration_s: 56.9091
      estimate_path_m: 11.3154
      waypoint_time_mean_s: 0.2684
      waypoint_time_p95_s: 0.4251
      mean_distance_to_target_m: 0.1945
      waypoints: 212
      completed: true
    simulated:
      duration_s: 67.0583
      estimate_path_m: 11.0705
      waypoint_time_mean_s: 0.3163
      waypoint_time_p95_s: 1.1467
      mean_distance_to_target_m: 0.2001
      waypoints: 212
      completed: true
    duration_error: 0.1783
    path_error: -0.0216
    logged_tail_s: 25.17
  '20180208190525':
    logged:
      duration_s: 69.9375
      estimate_path_m: 12.9105
      waypoint_time_mean_s: 0.186
      waypoint_time_p95_s: 0.6488
      mean_distance_to_target_m: 0.3794
      waypoints: 376
      completed: true
    simulated:
      duration_s: 72.2732
      estimate_path_m: 13.9721
      waypoint_time_mean_s: 0.1929
      waypoint_time_p95_s: 0.5494
      mean_distance_to_target_m: 0.3827
      waypoints: 375
      completed: true
    duration_error: 0.0334
    path_error: 0.0822
    logged_tail_s: 0.0
  '20180208191030':
    logged:
      duration_s: 70.8571
      estimate_path_m: 12.906
      waypoint_time_mean_s: 0.1817
      waypoint_time_p95_s: 0.4404
      mean_distance_to_target_m: 0.3839
      waypoints: 390
      completed: true
    simulated:
      duration_s: 78.9138
      estimate_path_m: 14.7191
      waypoint_time_mean_s: 0.2032
      waypoint_time_p95_s: 0.5787
      mean_distance_to_target_m: 0.386
      waypoints: 388
      completed: true
    duration_error: 0.1137
    path_error: 0.1405
    logged_tail_s: 0.0
  '20180208191449':
    logged:
      duration_s: 76.9444
      estimate_path_m: 13.8908
      waypoint_time_mean_s: 0.1695
      waypoint_time_p95_s: 0.5
      mean_distance_to_target_m: 0.3662
      waypoints: 454
      completed: true
    simulated:
      duration_s: 75.2394
      estimate_path_m: 14.6902
      waypoint_time_mean_s: 0.1664
      waypoint_time_p95_s: 0.5249
      mean_distance_to_target_m: 0.3732
      waypoints: 452
      completed: true
    duration_error: -0.0222
    path_error: 0.0576
    logged_tail_s: 0.0
  '20180208192547':
    logged:
      duration_s: 20.875
      estimate_path_m: 3.9014
      waypoint_time_mean_s: 0.1033
      waypoint_time_p95_s: 0.1843
      mean_distance_to_target_m: 0.3326
      waypoints: 202
      completed: true
    simulated:
      duration_s: 18.4333
      estimate_path_m: 3.4253
      waypoint_time_mean_s: 0.0913
      waypoint_time_p95_s: 0.2691
      mean_distance_to_target_m: 0.3373
      waypoints: 202
      completed: true
    duration_error: -0.117
    path_error: -0.122
    logged_tail_s: 8.22
  '20180208193007':
    logged:
      duration_s: 76.9524
      estimate_path_m: 19.9576
      waypoint_time_mean_s: 0.1895
      waypoint_time_p95_s: 0.3333
      mean_distance_to_target_m: 0.3918
      waypoints: 406
      completed: true
    simulated:
      duration_s: 73.9154
      estimate_path_m: 15.5675
      waypoint_time_mean_s: 0.1821
      waypoint_time_p95_s: 0.4773
      mean_distance_to_target_m: 0.4032
      waypoints: 406
      completed: true
    duration_error: -0.0395
    path_error: -0.22
    logged_tail_s: 0.0
  '20180208193507':
    logged:
      duration_s: 31.75
      estimate_path_m: 6.4401
      waypoint_time_mean_s: 0.1351
      waypoint_time_p95_s: 0.3375
      mean_distance_to_target_m: 0.3643
      waypoints: 235
      completed: true
    simulated:
      duration_s: 26.725
      estimate_path_m: 5.1757
      waypoint_time_mean_s: 0.1137
      waypoint_time_p95_s: 0.3432
      mean_distance_to_target_m: 0.3513
      waypoints: 235
      completed: true
    duration_error: -0.1583
    path_error: -0.1963
    logged_tail_s: 26.25
  '20180208200116':
    logged:
      duration_s: 40.5
      estimate_path_m: 10.787
      waypoint_time_mean_s: 0.7364
      waypoint_time_p95_s: 3.0267
      mean_distance_to_target_m: 0.6626
      waypoints: 55
      completed: true
    simulated:
      duration_s: 45.8889
      estimate_path_m: 9.4699
      waypoint_time_mean_s: 0.8343
      waypoint_time_p95_s: 1.8597
      mean_distance_to_target_m: 0.7719
      waypoints: 55
      completed: true
    duration_error: 0.1331
    path_error: -0.1221
    logged_tail_s: 6.67
held_out:
  '20180208183103':
    logged:
      duration_s: 83.9286
      estimate_path_m: 14.5004
      waypoint_time_mean_s: 0.1907
      waypoint_time_p95_s: 0.5675
      mean_distance_to_target_m: 0.3797
      waypoints: 440
      completed: true
    simulated:
      duration_s: 82.9244
      estimate_path_m: 15.1877
      waypoint_time_mean_s: 0.1893
      waypoint_time_p95_s: 0.5012
      mean_distance_to_target_m: 0.3836
      waypoints: 438
      completed: true
    duration_error: -0.012
    path_error: 0.0474
    logged_tail_s: 0.0
    fitted_on:
    - '20180208184356'
    - '20180208190525'
    - '20180208191449'
    - '20180208192547'
    - '20180208193007'
    params:
      reel_speed_max_m_s: 0.08101
      response_time_s: 1.01506
      wobble_std_m: 0.06708
      wobble_time_s: 1.84555
      sensor_delay_s: 0.5646
      angle_noise_rad: 0.01181
  '20180208184356':
    logged:
      duration_s: 76.9333
      estimate_path_m: 14.8836
      waypoint_time_mean_s: 0.1695
      waypoint_time_p95_s: 0.6558
      mean_distance_to_target_m: 0.3692
      waypoints: 454
      completed: true
    simulated:
      duration_s: 71.2531
      estimate_path_m: 13.698
      waypoint_time_mean_s: 0.1573
      waypoint_time_p95_s: 0.4575
      mean_distance_to_target_m: 0.3768
      waypoints: 453
      completed: true
    duration_error: -0.0738
    path_error: -0.0797
    logged_tail_s: 0.0
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190140'
    - '20180208191030'
    - '20180208193507'
    - '20180208200116'
    params:
      reel_speed_max_m_s: 0.09369
      response_time_s: 0.97305
      wobble_std_m: 0.04932
      wobble_time_s: 2.16837
      sensor_delay_s: 0.38048
      angle_noise_rad: 0.01873
  '20180208185804':
    logged:
      duration_s: 74.9231
      estimate_path_m: 13.1084
      waypoint_time_mean_s: 0.1966
      waypoint_time_p95_s: 0.5833
      mean_distance_to_target_m: 0.3813
      waypoints: 381
      completed: true
    simulated:
      duration_s: 78.5648
      estimate_path_m: 15.1562
      waypoint_time_mean_s: 0.2071
      waypoint_time_p95_s: 0.6524
      mean_distance_to_target_m: 0.3857
      waypoints: 379
      completed: true
    duration_error: 0.0486
    path_error: 0.1562
    logged_tail_s: 0.0
    fitted_on:
    - '20180208184356'
    - '20180208190525'
    - '20180208191449'
    - '20180208192547'
    - '20180208193007'
    params:
      reel_speed_max_m_s: 0.08101
      response_time_s: 1.01506
      wobble_std_m: 0.06708
      wobble_time_s: 1.84555
      sensor_delay_s: 0.5646
      angle_noise_rad: 0.01181
  '20180208190140':
    logged:
      duration_s: 56.9091
      estimate_path_m: 11.3154
      waypoint_time_mean_s: 0.2684
      waypoint_time_p95_s: 0.4251
      mean_distance_to_target_m: 0.1945
      waypoints: 212
      completed: true
    simulated:
      duration_s: 79.4524
      estimate_path_m: 13.9838
      waypoint_time_mean_s: 0.3748
      waypoint_time_p95_s: 1.7233
      mean_distance_to_target_m: 0.2067
      waypoints: 212
      completed: true
    duration_error: 0.3961
    path_error: 0.2358
    logged_tail_s: 25.17
    fitted_on:
    - '20180208184356'
    - '20180208190525'
    - '20180208191449'
    - '20180208192547'
    - '20180208193007'
    params:
      reel_speed_max_m_s: 0.08101
      response_time_s: 1.01506
      wobble_std_m: 0.06708
      wobble_time_s: 1.84555
      sensor_delay_s: 0.5646
      angle_noise_rad: 0.01181
  '20180208190525':
    logged:
      duration_s: 69.9375
      estimate_path_m: 12.9105
      waypoint_time_mean_s: 0.186
      waypoint_time_p95_s: 0.6488
      mean_distance_to_target_m: 0.3794
      waypoints: 376
      completed: true
    simulated:
      duration_s: 73.941
      estimate_path_m: 14.375
      waypoint_time_mean_s: 0.197
      waypoint_time_p95_s: 0.561
      mean_distance_to_target_m: 0.3841
      waypoints: 375
      completed: true
    duration_error: 0.0572
    path_error: 0.1134
    logged_tail_s: 0.0
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190140'
    - '20180208191030'
    - '20180208193507'
    - '20180208200116'
    params:
      reel_speed_max_m_s: 0.09369
      response_time_s: 0.97305
      wobble_std_m: 0.04932
      wobble_time_s: 2.16837
      sensor_delay_s: 0.38048
      angle_noise_rad: 0.01873
  '20180208191030':
    logged:
      duration_s: 70.8571
      estimate_path_m: 12.906
      waypoint_time_mean_s: 0.1817
      waypoint_time_p95_s: 0.4404
      mean_distance_to_target_m: 0.3839
      waypoints: 390
      completed: true
    simulated:
      duration_s: 74.5964
      estimate_path_m: 14.1664
      waypoint_time_mean_s: 0.1914
      waypoint_time_p95_s: 0.5675
      mean_distance_to_target_m: 0.3836
      waypoints: 390
      completed: true
    duration_error: 0.0528
    path_error: 0.0977
    logged_tail_s: 0.0
    fitted_on:
    - '20180208184356'
    - '20180208190525'
    - '20180208191449'
    - '20180208192547'
    - '20180208193007'
    params:
      reel_speed_max_m_s: 0.08101
      response_time_s: 1.01506
      wobble_std_m: 0.06708
      wobble_time_s: 1.84555
      sensor_delay_s: 0.5646
      angle_noise_rad: 0.01181
  '20180208191449':
    logged:
      duration_s: 76.9444
      estimate_path_m: 13.8908
      waypoint_time_mean_s: 0.1695
      waypoint_time_p95_s: 0.5
      mean_distance_to_target_m: 0.3662
      waypoints: 454
      completed: true
    simulated:
      duration_s: 75.6089
      estimate_path_m: 14.1027
      waypoint_time_mean_s: 0.167
      waypoint_time_p95_s: 0.5518
      mean_distance_to_target_m: 0.3748
      waypoints: 453
      completed: true
    duration_error: -0.0174
    path_error: 0.0153
    logged_tail_s: 0.0
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190140'
    - '20180208191030'
    - '20180208193507'
    - '20180208200116'
    params:
      reel_speed_max_m_s: 0.09369
      response_time_s: 0.97305
      wobble_std_m: 0.04932
      wobble_time_s: 2.16837
      sensor_delay_s: 0.38048
      angle_noise_rad: 0.01873
  '20180208192547':
    logged:
      duration_s: 20.875
      estimate_path_m: 3.9014
      waypoint_time_mean_s: 0.1033
      waypoint_time_p95_s: 0.1843
      mean_distance_to_target_m: 0.3326
      waypoints: 202
      completed: true
    simulated:
      duration_s: 18.4663
      estimate_path_m: 3.3999
      waypoint_time_mean_s: 0.0914
      waypoint_time_p95_s: 0.2654
      mean_distance_to_target_m: 0.3385
      waypoints: 202
      completed: true
    duration_error: -0.1154
    path_error: -0.1285
    logged_tail_s: 8.22
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190140'
    - '20180208191030'
    - '20180208193507'
    - '20180208200116'
    params:
      reel_speed_max_m_s: 0.09369
      response_time_s: 0.97305
      wobble_std_m: 0.04932
      wobble_time_s: 2.16837
      sensor_delay_s: 0.38048
      angle_noise_rad: 0.01873
  '20180208193007':
    logged:
      duration_s: 76.9524
      estimate_path_m: 19.9576
      waypoint_time_mean_s: 0.1895
      waypoint_time_p95_s: 0.3333
      mean_distance_to_target_m: 0.3918
      waypoints: 406
      completed: true
    simulated:
      duration_s: 79.6029
      estimate_path_m: 17.8006
      waypoint_time_mean_s: 0.1961
      waypoint_time_p95_s: 0.4741
      mean_distance_to_target_m: 0.4021
      waypoints: 406
      completed: true
    duration_error: 0.0344
    path_error: -0.1081
    logged_tail_s: 0.0
    fitted_on:
    - '20180208183103'
    - '20180208185804'
    - '20180208190140'
    - '20180208191030'
    - '20180208193507'
    - '20180208200116'
    params:
      reel_speed_max_m_s: 0.09369
      response_time_s: 0.97305
      wobble_std_m: 0.04932
      wobble_time_s: 2.16837
      sensor_delay_s: 0.38048
      angle_noise_rad: 0.01873
  '20180208193507':
    logged:
      duration_s: 31.75
      estimate_path_m: 6.4401
      waypoint_time_mean_s: 0.1351
      waypoint_time_p95_s: 0.3375
      mean_distance_to_target_m: 0.3643
      waypoints: 235
      completed: true
    simulated:
      duration_s: 29.875
      estimate_path_m: 5.7504
      waypoint_time_mean_s: 0.1271
      waypoint_time_p95_s: 0.4136
      mean_distance_to_target_m: 0.3531
      waypoints: 235
      completed: true
    duration_error: -0.0591
    path_error: -0.1071
    logged_tail_s: 26.25
    fitted_on:
    - '20180208184356'
    - '20180208190525'
    - '20180208191449'
    - '20180208192547'
    - '20180208193007'
    params:
      reel_speed_max_m_s: 0.08101
      response_time_s: 1.01506
      wobble_std_m: 0.06708
      wobble_time_s: 1.84555
      sensor_delay_s: 0.5646
      angle_noise_rad: 0.01181
  '20180208200116':
    logged:
      duration_s: 40.5
      estimate_path_m: 10.787
      waypoint_time_mean_s: 0.7364
      waypoint_time_p95_s: 3.0267
      mean_distance_to_target_m: 0.6626
      waypoints: 55
      completed: true
    simulated:
      duration_s: 53.8889
      estimate_path_m: 11.2964
      waypoint_time_mean_s: 0.9798
      waypoint_time_p95_s: 2.1422
      mean_distance_to_target_m: 0.8008
      waypoints: 55
      completed: true
    duration_error: 0.3306
    path_error: 0.0472
    logged_tail_s: 6.67
    fitted_on:
    - '20180208184356'
    - '20180208190525'
    - '20180208191449'
    - '20180208192547'
    - '20180208193007'
    params:
      reel_speed_max_m_s: 0.08101
      response_time_s: 1.01506
      wobble_std_m: 0.06708
      wobble_time_s: 1.84555
      sensor_delay_s: 0.5646
      angle_noise_rad: 0.01181
