from granmix.cli import main

main()
