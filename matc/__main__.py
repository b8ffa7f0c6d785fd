from matc.cli import main

main()
