from gcs_alliance.cli.main import main

raise SystemExit(main())
